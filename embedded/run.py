"""`make embedded`: the float control step on a Cortex-M4F, cross-compiled and run in QEMU.

    python embedded/run.py [--arm arms/tachi_dd3.toml] [--out embedded/build/results.md]

The golden trace is a 3-joint cartesian run: any arm file with 3 revolute joints and
`encoder_counts_per_rev` on every joint works (the size targets are the paper's arm's);
another arm is refused with one line (exit 2) before anything is built or written.

1. generates the --c-scalar float build of the arm into embedded/build/gen/;
2. cross-compiles <arm>.c and <arm>_step.c for Cortex-M4F (derive.backends.cflags:
   C99 -Wall -Wextra -pedantic -Werror -Wdouble-promotion, -mcpu=cortex-m4 -mthumb
   -mfloat-abi=hard -mfpu=fpv4-sp-d16 -O2) and reports text/data/bss per function and for
   the whole step, library code pulled in at link included (from the linker map);
3. writes the golden trace (embedded/golden_trace.py: the Python runtime, double) as C
   tables, links the bare-metal replay program (startup.c, semihost.c, replay.c,
   mps2_an386.ld) and runs it on QEMU's mps2-an386 board with -icount shift=0;
4. compares every output with the Python step (tolerance below) and turns the SysTick
   counts into an instruction-count proxy per step (calibrated by a loop of known length);
5. measures the float sincos kernel's error on the host (every float, sincosf_check.c);
6. writes --out (default embedded/build/results.md; `make embedded-results`: the committed
   embedded/results.{md,json}) and results.json beside it, atomically. Exits 1 if a target
   is missed, 2 if a tool is missing or the arm cannot run the golden trace.

Tolerance: the float step's torque may differ from the double Python step's by at most
TORQUE_TOLERANCE (1e-4) of each joint's torque limit, at every step of the trace.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import struct
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

from derive.backends.cflags import C_FLAGS, C_FLOAT_FLAGS, CORTEX_M4F_FLAGS  # noqa: E402

if HERE not in sys.path:
    sys.path.insert(0, HERE)
from arm_check import check_arm, write_atomic  # noqa: E402

TORQUE_TOLERANCE = 1e-4          # of the torque limit
FLASH_TARGET = 16 * 1024         # bytes, the step with the model (text + data)
RAM_TARGET = 1024                # bytes, one arm's state
PAPER_STEP_S = 3.5e-3            # the paper's 80386 control period
BUDGET_10KHZ_S = 1e-4
M4F_CLOCKS_HZ = (80e6, 168e6)    # typical Cortex-M4F clocks, for the proxy's time range
TOOLS = ("arm-none-eabi-gcc", "arm-none-eabi-size", "arm-none-eabi-nm", "qemu-system-arm")
QEMU_TIMEOUT_S = 300


class EmbeddedError(Exception):
    pass


def run(cmd, **kw):
    r = subprocess.run(cmd, capture_output=True, text=True, **kw)
    if r.returncode != 0:
        raise EmbeddedError(f"command failed ({r.returncode}): {' '.join(cmd)}\n"
                            f"{r.stdout}{r.stderr}")
    return r.stdout


def check_tools():
    missing = [t for t in TOOLS if shutil.which(t) is None]
    if missing:
        print(f"embedded: missing tools: {', '.join(missing)}; `make embedded` installs them "
              "(Debian packages gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm)",
              file=sys.stderr)
        sys.exit(2)


def generate_float(arm_file, gen_root, scalar="float"):
    from derive.generate import generate
    res = generate(arm_file, out_root=gen_root, c_scalar=scalar, force=True,
                   replace_other=True)
    return res.module, str(res.out_dir)


def cross_compile(gen_dir, module, build, spaces, used_space):
    """Objects of the model and of the step, the step twice: everything compiled in (every
    task space, the unified strategy, eq. 29), and the paper's step (eq. 8, the force
    estimate, the estimators) in `used_space` only (<ARM>_STEP_NO_<SPACE> for the others,
    <ARM>_STEP_NO_UNIFIED, <ARM>_STEP_NO_ERROR_ZEROING, <ARM>_STEP_NO_FRICTION_LAWS)."""
    flags = C_FLAGS + C_FLOAT_FLAGS + CORTEX_M4F_FLAGS + ["-ffunction-sections",
                                                         "-fdata-sections"]
    P = module.upper()
    one = [f"-D{P}_STEP_NO_{sp.upper()}" for sp in spaces if sp != used_space] + \
        [f"-D{P}_STEP_NO_UNIFIED", f"-D{P}_STEP_NO_ERROR_ZEROING",
         f"-D{P}_STEP_NO_FRICTION_LAWS"]
    objs = {}
    for key, name, extra in ((module, module, []), (f"{module}_step", f"{module}_step", []),
                             (f"{module}_step_{used_space}", f"{module}_step", one)):
        obj = os.path.join(build, f"{key}.o")
        run(["arm-none-eabi-gcc", *flags, *extra, "-I", gen_dir, "-c",
             os.path.join(gen_dir, f"{name}.c"), "-o", obj])
        objs[key] = obj
    return objs, flags, one


def section_sizes(obj):
    """Per function/object (name -> {text, data, bss}) from `size -A` of an object built
    with -ffunction-sections -fdata-sections."""
    out = run(["arm-none-eabi-size", "-A", obj])
    per = {}
    for line in out.splitlines():
        m = re.match(r"^(\.\S+)\s+(\d+)\s+\d+$", line.strip())
        if not m:
            continue
        sec, size = m.group(1), int(m.group(2))
        if size == 0:
            continue
        for prefix, kind in ((".text.", "text"), (".rodata.", "text"), (".data.", "data"),
                             (".bss.", "bss")):
            if sec.startswith(prefix):
                sym = sec[len(prefix):]
                per.setdefault(sym, {"text": 0, "data": 0, "bss": 0})[kind] += size
                break
        else:
            if sec in (".text", ".rodata"):
                per.setdefault("(unnamed)", {"text": 0, "data": 0, "bss": 0})["text"] += size
    return per


def berkeley(obj):
    out = run(["arm-none-eabi-size", obj]).splitlines()[1].split()
    return {"text": int(out[0]), "data": int(out[1]), "bss": int(out[2])}


def map_sizes(map_file):
    """Bytes of each input object placed in the linked program (.text/.rodata/.data/.bss),
    from the GNU ld map: {object: {text, data, bss}}."""
    sizes = {}
    cur = None
    pat = re.compile(r"^\s*(\.(?:text|rodata|data|bss)\S*)?\s+0x([0-9a-f]+)\s+0x([0-9a-f]+)\s+(\S+)$")
    with open(map_file) as fh:
        lines = fh.read().split("Linker script and memory map", 1)[-1].splitlines()
    for line in lines:
        s = line.rstrip()
        m1 = re.match(r"^ (\.(?:text|rodata|data|bss)\S*)$", s)
        if m1:                     # a long section name on its own line
            cur = m1.group(1)
            continue
        m = pat.match(s)
        if not m:
            cur = None if s and not s.startswith(" ") else cur
            continue
        sec = m.group(1) or cur
        cur = None
        if sec is None:
            continue
        size, obj = int(m.group(3), 16), m.group(4)
        if size == 0 or not obj.endswith((".o", ")")):
            continue
        kind = "bss" if sec.startswith(".bss") else "data" if sec.startswith(".data") \
            else "text"
        key = os.path.basename(obj)
        sizes.setdefault(key, {"text": 0, "data": 0, "bss": 0})[kind] += size
    return sizes


def link_replay(gen_dir, module, build, flags, trace, step_objs, defines):
    """Link the replay program once per step variant: {variant: (elf, map)}. The replay
    program is compiled with the variant's defines (they change the state struct)."""
    from golden_trace import c_header
    with open(os.path.join(build, "trace.h"), "w") as fh:
        fh.write(c_header(trace, "float"))
    common = []
    for name in ("startup", "semihost"):
        obj = os.path.join(build, f"{name}.o")
        run(["arm-none-eabi-gcc", *flags, "-I", gen_dir, "-I", build, "-I", HERE, "-c",
             os.path.join(HERE, f"{name}.c"), "-o", obj])
        common.append(obj)
    out = {}
    for variant, step_obj in step_objs.items():
        obj = os.path.join(build, f"replay_{variant}.o")
        run(["arm-none-eabi-gcc", *flags, *defines[variant], "-I", gen_dir, "-I", build,
             "-I", HERE, "-c", os.path.join(HERE, "replay.c"), "-o", obj])
        objs = common + [obj]
        elf = os.path.join(build, f"replay_{variant}.elf")
        mp = os.path.join(build, f"replay_{variant}.map")
        run(["arm-none-eabi-gcc", *CORTEX_M4F_FLAGS, "-nostartfiles", "--specs=nano.specs",
             "--specs=nosys.specs", "-T", os.path.join(HERE, "mps2_an386.ld"),
             "-Wl,--gc-sections", f"-Wl,-Map={mp}", "-o", elf, *objs, step_obj,
             os.path.join(build, f"{module}.o"), "-lm"])
        out[variant] = (elf, mp)
    return out


def linked_sizes(map_file, module, step_obj):
    """(step + model, library code they pull in) text/data/bss in a linked replay program
    (everything but the replay program's own objects)."""
    linked = map_sizes(map_file)
    ours = (f"{module}.o", os.path.basename(step_obj))
    harness = ("startup.o", "semihost.o", "replay_all_spaces.o", "replay_one_space.o")
    step = {k: sum(linked.get(o, {}).get(k, 0) for o in ours) for k in ("text", "data", "bss")}
    lib = {k: sum(v[k] for o, v in linked.items() if o not in ours and o not in harness)
           for k in ("text", "data", "bss")}
    libs = {o: v for o, v in linked.items() if o not in ours and o not in harness}
    return step, lib, libs


def run_qemu(elf):
    cmd = ["qemu-system-arm", "-M", "mps2-an386", "-cpu", "cortex-m4", "-nographic",
           "-monitor", "none", "-serial", "none",
           "-semihosting-config", "enable=on,target=native", "-icount", "shift=0",
           "-kernel", elf]
    t0 = time.perf_counter()
    try:
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=QEMU_TIMEOUT_S,
                           stdin=subprocess.DEVNULL)
    except subprocess.TimeoutExpired:
        raise EmbeddedError(f"QEMU did not finish in {QEMU_TIMEOUT_S} s: {' '.join(cmd)}")
    if r.returncode != 0:
        raise EmbeddedError(f"the replay program failed on QEMU (exit {r.returncode}):\n"
                            f"{r.stdout[-2000:]}{r.stderr[-2000:]}")
    return r.stdout + r.stderr, cmd, time.perf_counter() - t0   # semihosting writes to stderr


def f32(h):
    return struct.unpack("<f", struct.pack("<I", int(h, 16)))[0]


def parse_replay(text, n):
    outputs, ticks, calib, sizes = [], [], None, None
    for line in text.splitlines():
        parts = line.split()
        if not parts:
            continue
        if parts[0] == "C":
            calib = (int(parts[1], 16), int(parts[2], 16))
        elif parts[0] == "S":
            code = int(parts[2], 16)
            vals = [f32(h) for h in parts[3:3 + n + 3]]
            outputs.append((code, vals[:n], vals[n:]))
            ticks.append(int(parts[3 + n + 3], 16))
        elif parts[0] == "E":
            sizes = (int(parts[1], 16), int(parts[2], 16))
    if calib is None or sizes is None:
        raise EmbeddedError(f"unexpected replay output:\n{text[-2000:]}")
    return outputs, ticks, calib, sizes


def sincos_error(gen_dir, module, build):
    exe = os.path.join(build, "sincosf_check")
    run(["gcc", *C_FLAGS, "-O2", f'-DMODEL_C="{module}.c"', f"-DSINCOS={module}_sincos",
         "-I", gen_dir, os.path.join(HERE, "sincosf_check.c"), "-o", exe, "-lm"])
    near = json.loads(run([exe, "9.5367431640625e-07", "3.14159265", "1"]))
    far = json.loads(run([exe, "3.14159265", "8192", "1"]))
    return {"pi": near, "8192": far}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--arm", default=os.path.join(ROOT, "arms", "tachi_dd3.toml"))
    ap.add_argument("--out", default=os.path.join(HERE, "build", "results.md"),
                    help="the report (results.json is written beside it); default "
                         "embedded/build/results.md; `make embedded-results` writes the "
                         "committed embedded/results.md")
    ap.add_argument("--build", default=os.path.join(HERE, "build"))
    args = ap.parse_args(argv)
    why = check_arm(args.arm)
    if why:
        print(f"embedded: error: {why}", file=sys.stderr)
        return 2
    check_tools()
    sys.path.insert(0, HERE)
    from golden_trace import compare, make_trace
    build = args.build
    os.makedirs(build, exist_ok=True)
    try:
        module, gen_dir = generate_float(args.arm, os.path.join(build, "gen"))
        # the reference: the same arm's double-precision Python step
        _, ref_dir = generate_float(args.arm, os.path.join(build, "ref"), scalar="double")
        trace = make_trace(ref_dir)
        trace["arm"] = module           # the C prefix (make_trace records what it loaded)
        spaces = trace["spaces"]
        used = "cartesian"
        objs, flags, one = cross_compile(gen_dir, module, build, spaces, used)
        per_fn = {k: section_sizes(v) for k, v in objs.items()}
        whole = {k: berkeley(v) for k, v in objs.items()}
        variants = {"all_spaces": objs[f"{module}_step"], "one_space": objs[f"{module}_step_{used}"]}
        linked = link_replay(gen_dir, module, build, flags, trace, variants,
                             {"all_spaces": [], "one_space": one})
        text, qemu_cmd, qemu_s = run_qemu(linked["one_space"][0])
        outputs, ticks, (cal_ticks, cal_instr), (state_b, cfg_b) = parse_replay(text, trace["n"])
        # the full build (both spaces, unified strategy, eq. 29) replays the same trace
        text_all, _, _ = run_qemu(linked["all_spaces"][0])
        outputs_all, _, _, (state_all, _) = parse_replay(text_all, trace["n"])
        sc = sincos_error(gen_dir, module, build)
        import pose_step            # the 6-joint pose step (no size target)
        pose = pose_step.measure(build)
    except EmbeddedError as e:
        print(f"embedded: error: {e}", file=sys.stderr)
        return 1
    agree = compare(trace, outputs)
    agree_all = compare(trace, outputs_all)
    ipt = cal_instr / cal_ticks
    instr = [t * ipt for t in ticks]
    running = [x for x, o in zip(instr, outputs) if o[0] == 0]
    sizes = {}
    for variant, step_obj in variants.items():
        step, lib, libs = linked_sizes(linked[variant][1], module, step_obj)
        sizes[variant] = {"step_and_model": step, "library": lib, "library_objects": libs,
                          "flash": step["text"] + step["data"] + lib["text"] + lib["data"]}
    flash = sizes["one_space"]["flash"]
    res = {
        "arm": module, "scalar": "float", "flags": flags, "one_space_defines": one,
        "used_space": used, "objects": whole, "functions": per_fn, "linked": sizes,
        "flash_bytes": flash, "state_bytes": state_b, "config_bytes": cfg_b,
        "state_bytes_all": state_all, "agreement_all": agree_all,
        "agreement": agree, "tolerance_rel_limit": TORQUE_TOLERANCE,
        "icount": {"instr_per_tick": ipt, "calibration": [cal_ticks, cal_instr],
                   "mean": sum(running) / len(running), "max": max(running),
                   "min": min(running), "steps_timed": len(running)},
        "qemu": " ".join(qemu_cmd).replace(ROOT + os.sep, ""), "qemu_seconds": round(qemu_s, 1),
        "sincos": sc, "pose": pose,
    }
    ok = {"torque within 1e-4 of the limit": max(agree["tau_rel_limit"],
                                                 agree_all["tau_rel_limit"]) <= TORQUE_TOLERANCE,
          "same fault codes": agree["fault_mismatch"] == 0 and agree_all["fault_mismatch"] == 0,
          f"flash <= {FLASH_TARGET} B (one task space)": flash <= FLASH_TARGET,
          f"state <= {RAM_TARGET} B": state_b <= RAM_TARGET,
          "pose step: same fault codes": pose["agreement"]["fault_mismatch"] == 0}
    res["targets"] = ok
    out_json = os.path.splitext(args.out)[0] + ".json"
    write_atomic(out_json, json.dumps(res, indent=2, sort_keys=True) + "\n")
    write_atomic(args.out, report(res) + pose_step.report(pose))
    print(f"embedded: wrote {os.path.relpath(args.out, ROOT)} and "
          f"{os.path.relpath(out_json, ROOT)}")
    for k, v in ok.items():
        print(f"embedded: {'ok  ' if v else 'FAIL'} {k}")
    print(f"embedded: torque error {agree['tau_rel_limit']:.2e} of the limit, flash {flash} B, "
          f"state {state_b} B, ~{res['icount']['mean']:.0f} instructions per step (proxy)")
    print(f"embedded: pose step ({pose['arm']}, {pose['n']} joints): flash {pose['flash_bytes']} B, "
          f"state {pose['state_bytes']} B, ~{pose['icount']['mean']:.0f} instructions per step")
    return 0 if all(ok.values()) else 1


def report(r):
    ic = r["icount"]
    a = r["agreement"]
    lines = [
        "# The float control step on a Cortex-M4F (QEMU mps2-an386)",
        "",
        "Written by `make embedded` (`python embedded/run.py`); do not edit by hand.",
        f"Arm `{r['arm']}`, `python -m derive --c-scalar float`, compiled with",
        f"`arm-none-eabi-gcc {' '.join(r['flags'])}`.",
        "",
        "## Targets",
        "",
        "| target | result |",
        "|---|---|",
    ]
    for k, v in r["targets"].items():
        lines.append(f"| {k} | {'met' if v else '**missed**'} |")
    lines += [
        "",
        "## Size",
        "",
        "Whole objects (`arm-none-eabi-size`, bytes):",
        "",
        "| object | text | data | bss |",
        "|---|---:|---:|---:|",
    ]
    for k, v in r["objects"].items():
        lines.append(f"| `{k}.o` | {v['text']} | {v['data']} | {v['bss']} |")
    lines += [
        "",
        "Linked into the replay program (`--gc-sections`: only what the step reaches), bytes:",
        "",
        "| build | step + model text | library text + data (libm, libc, libgcc) | flash total |",
        "|---|---:|---:|---:|",
    ]
    for variant, label in (("all_spaces", "everything: both task spaces, unified strategy, eq. 29"),
                           ("one_space", f"{r['used_space']} only (`{' '.join(r['one_space_defines'])}`)")):
        v = r["linked"][variant]
        lines.append(f"| {label} | {v['step_and_model']['text'] + v['step_and_model']['data']} | "
                     f"{v['library']['text'] + v['library']['data']} | {v['flash']} |")
    lines += [
        "",
        f"Flash of the paper's step (eq. 8, the force estimate and the estimators, one task "
        f"space; the unified strategy and eq. 29 compiled out): **{r['flash_bytes']} B** "
        f"(target <= 16384 B). With everything compiled in (both spaces chosen at run time "
        f"by `cfg.space`, the unified strategy, eq. 29) it is "
        f"{r['linked']['all_spaces']['flash']} B.",
        f"RAM per arm state: `sizeof(<arm>_step_state)` = **{r['state_bytes']} B** for the "
        f"paper's step (target <= 1024 B), {r['state_bytes_all']} B with everything; the "
        f"configuration struct is {r['config_bytes']} B and is only needed at init. The step "
        "keeps no other state (no static mutable data: bss 0 in both objects). Both builds "
        "replay the trace: torque error "
        f"{r['agreement']['tau_rel_limit']:.2e} and {r['agreement_all']['tau_rel_limit']:.2e} "
        "of the limit.",
        "",
        "The largest library parts: "
        + ", ".join(f"`{o}` {v['text'] + v['data']} B" for o, v in sorted(
            r["linked"]["one_space"]["library_objects"].items(),
            key=lambda kv: -(kv[1]["text"] + kv[1]["data"]))[:6])
        + " (the soft 64-bit integer to float conversion of the encoder counts, expf, "
        "floorf and ceilf of `_step_init`; memcpy and memset serve the replay program too).",
        "",
        "Per function (`-ffunction-sections -fdata-sections`, `size -A`; text includes "
        "read-only data):",
        "",
        "| object | function or data | text | data | bss |",
        "|---|---|---:|---:|---:|",
    ]
    for obj, fns in r["functions"].items():
        for fn, v in sorted(fns.items(), key=lambda kv: -kv[1]["text"]):
            lines.append(f"| `{obj}.o` | `{fn}` | {v['text']} | {v['data']} | {v['bss']} |")
    lines += [
        "",
        "## Agreement with the double-precision Python step",
        "",
        f"The golden trace (`embedded/golden_trace.py`): {a['steps']} steps of 3.5 ms from a "
        "closed-loop run of the Python runtime on the simulated arm, with "
        f"{a['contact_steps']} steps in contact with a wall, a gain change, an encoder "
        f"jump that latches FAULT_ENCODER_JUMP ({a['fault_steps']} faulted steps at zero "
        "torque) and a reset. QEMU replays the same inputs through the float step and prints "
        "the outputs' bit patterns.",
        "",
        "| quantity | max abs difference | of the torque limit |",
        "|---|---:|---:|",
    ]
    for i, d in enumerate(a["tau_abs"]):
        lines.append(f"| tau[{i}] (N*m) | {d:.3e} | |")
    lines += [
        f"| tau, worst joint | | **{a['tau_rel_limit']:.2e}** (tolerance "
        f"{r['tolerance_rel_limit']:.0e}) |",
        f"| Fe (N) | {a['Fe_abs']:.3e} | |",
        f"| fault code mismatches | {a['fault_mismatch']} | |",
        "",
        "## Instruction-count proxy",
        "",
        "QEMU runs with `-icount shift=0`, so its virtual clock, and with it the SysTick "
        "counter the replay program reads around each step call, advances with the number "
        "of executed instructions. A loop of "
        f"{ic['calibration'][1]} instructions took {ic['calibration'][0]} ticks "
        f"({ic['instr_per_tick']:.2f} instructions per tick). This counts instructions, not "
        "cycles: a real Cortex-M4F adds wait states, pipeline refills and multi-cycle "
        "instructions (VDIV, VSQRT: 14 cycles), so it is a proxy, not a timing.",
        "",
        "| per step (running, not faulted) | instructions |",
        "|---|---:|",
        f"| mean over {ic['steps_timed']} steps | {ic['mean']:.0f} |",
        f"| min | {ic['min']:.0f} |",
        f"| max | {ic['max']:.0f} |",
        "",
    ]
    lo, hi = M4F_CLOCKS_HZ
    t_hi = ic["max"] / lo
    t_lo = ic["max"] / hi
    lines += [
        f"At one instruction per cycle, the worst step is {t_lo * 1e6:.1f} us at "
        f"{hi / 1e6:.0f} MHz and {t_hi * 1e6:.1f} us at {lo / 1e6:.0f} MHz: "
        f"{PAPER_STEP_S / t_hi:.0f}x to {PAPER_STEP_S / t_lo:.0f}x below the paper's "
        f"3.5 ms (80386), and {100 * t_lo / BUDGET_10KHZ_S:.0f}% to "
        f"{100 * t_hi / BUDGET_10KHZ_S:.0f}% of a 10 kHz loop's 100 us budget.",
        "",
        "## Float sincos kernel",
        "",
        "Every float argument, against libm's double sin/cos (`embedded/sincosf_check.c`):",
        "",
        "| range | floats | sin max error | cos max error | max abs error |",
        "|---|---:|---:|---:|---:|",
    ]
    for label, key in (("2^-20 <= x <= pi", "pi"), ("pi <= x <= 8192", "8192")):
        s = r["sincos"][key]
        lines.append(f"| {label} | {s['count']} | {s['sin_ulp']:.2f} ulp | {s['cos_ulp']:.2f} "
                     f"ulp | {max(s['sin_abs'], s['cos_abs']):.2e} |")
    lines += [
        "",
        "Below 2^-20 the results were checked once over all 8.98e8 floats (0 ulp: sin x = x "
        "and cos x = 1 after rounding). Beyond pi the error in ulp grows near the zeros of "
        "sin and cos (the reduction is in float); the absolute error stays below 1e-7. NaN, "
        "infinity and |x| > 8192 give NaN (a float angle that large no longer resolves an "
        "encoder count), which the step turns into FAULT_TORQUE_NONFINITE (zero torque).",
        "",
        "## Command",
        "",
        "```",
        "make embedded-results   # = python embedded/run.py --out embedded/results.md, after installing the Debian tools",
        "```",
        "",
        f"QEMU: `{r['qemu']}` ({r['qemu_seconds']} s).",
        "",
    ]
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
