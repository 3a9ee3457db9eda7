// Peer benchmark of the 6-D eq. 8 (pose space): the generated C against Pinocchio C++,
// in one program, from the same ring of states (bench/pose_eq8.py builds and runs it).
//
//   bench_pose check MODEL.txt STATES NSTATES OUT      both outputs, ours then the peer's
//   bench_pose time  MODEL.txt STATES NSTATES CALLS REPEATS
//       "ours|pinocchio repeat ns_per_call" lines, the two interleaved per repeat
//
// MODEL.txt and the Peer (the Pinocchio model with armature, friction and the tool frame)
// are bench_pinocchio.cpp's, included below with its main renamed; the 6-D peer is
// pose_peer.h's PosePeer. It composes eq. 8 in 6-D as a Pinocchio user would (issue 19):
//   tau_id = rnea(q, qd, qdd) + Dv qd + Cr sgn(qd)
//   forwardKinematics(q, qd, qdd); updateFramePlacement; getFrameVelocity and
//   getFrameClassicalAcceleration (LOCAL_WORLD_ALIGNED) -> p, R, [v; w], [a; dw]
//   computeFrameJacobian(q, LOCAL_WORLD_ALIGNED) -> J (6 x n)
//   e = [p - p0, log3(R R0^T)]
//   Ta = tau_id - J^T [M (xdd - Xdd0) + B (xd - Xd0) + K e]      (6 x 6 products)
// Ours: <arm>_impedance_torque_pose at -O2, compiled as C in its own translation unit (no
// inlining into the loop), called through a one-line shim. State layout (doubles): q[n] qd[n] qdd[n] X0[12] Xd0[6]
// Xdd0[6] M[36] B[36] K[36].
#define main bench_pinocchio_main
#include "bench_pinocchio.cpp"
#undef main

#include "pose_peer.h"          // PosePeer: the 6-D peer

// ours: <arm>_impedance_torque_pose behind this name, in a per-arm C shim compiled with
// the generated C (bench/pose_eq8.py), so this file is compiled once for every arm
extern "C" void bench_pose_ours(const double *q, const double *qd, const double *qdd,
                                const double *X0, const double *Xd0, const double *Xdd0,
                                const double *M, const double *B, const double *K, double *tau);
#define OURS bench_pose_ours

static void ours(const double *s, int n, double *out)
{
    const double *x = s + 3 * n;
    OURS(s, s + n, s + 2 * n, x, x + 12, x + 18, x + 24, x + 60, x + 96, out);
}

int main(int argc, char **argv)
{
    const bool check = argc == 6 && std::strcmp(argv[1], "check") == 0;
    if (!check && !(argc == 7 && std::strcmp(argv[1], "time") == 0)) {
        std::fprintf(stderr, "usage: %s check MODEL STATES NSTATES OUT | time MODEL STATES NSTATES CALLS REPEATS\n", argv[0]);
        return 2;
    }
    Peer peer(argv[2]);
    PosePeer pp(peer);
    const int n = peer.n;
    const long nstates = std::atol(argv[4]), len = pp.len;
    std::vector<double> states(static_cast<size_t>(len * nstates)), out(n), sink(n, 0.0);
    FILE *fh = std::fopen(argv[3], "rb");
    if (!fh || std::fread(states.data(), sizeof(double) * len, nstates, fh) != static_cast<size_t>(nstates)) {
        std::fprintf(stderr, "%s: cannot read %ld states of %ld doubles\n", argv[3], nstates, len);
        return 2;
    }
    std::fclose(fh);
    if (check) {
        FILE *fo = std::fopen(argv[5], "wb");
        if (!fo) { std::perror(argv[5]); return 2; }
        for (int which = 0; which < 2; which++) {
            for (long k = 0; k < nstates; k++) {
                const double *s = states.data() + k * len;
                if (which == 0) ours(s, n, out.data()); else pp.eq8(s, out.data());
                std::fwrite(out.data(), sizeof(double), n, fo);
            }
        }
        std::fclose(fo);
        return 0;
    }
    const long calls = std::atol(argv[5]), repeats = std::atol(argv[6]), mask = nstates - 1;
    for (long r = 0; r < repeats; r++) {
        for (int which = 0; which < 2; which++) {
            const double t0 = now_ns();
            for (long c = 0; c < calls; c++) {
                const double *s = states.data() + (c & mask) * len;
                if (which == 0) ours(s, n, out.data()); else pp.eq8(s, out.data());
                sink[c % n] += out[c % n];
            }
            const double dt = (now_ns() - t0) / static_cast<double>(calls);
            std::printf("%s %ld %.3f\n", which == 0 ? "ours" : "pinocchio", r, dt);
        }
    }
    double total = 0.0;
    for (double x : sink) total += x;
    std::fprintf(stderr, "sink %g\n", total);
    return 0;
}
