// Eq. 8 as a user's controller calls it (issue 22), against Pinocchio C++ in the same
// process (bench/user_eq8.py builds and runs it):
//
//   bench_user check MODEL.txt LIB PREFIX STATES3 STATES6 NSTATES OUT
//   bench_user time  MODEL.txt LIB PREFIX STATES3 STATES6 NSTATES CALLS REPEATS
//       "space layout impl repeat ns_per_call" lines: space cartesian|pose, layout
//       packed|scattered, impl ours|pinocchio, all eight interleaved in every repeat
//
// Ours: the arm's generated .c built on its own as a user would (`gcc -O2 -fPIC -shared`,
// bench/user_eq8.py), opened with dlopen, <PREFIX>_impedance_torque_cartesian and
// <PREFIX>_impedance_torque_pose called through the dlsym'd pointers. The peers are
// pose_peer.h's (rnea, the LOCAL_WORLD_ALIGNED frame Jacobian, the classical acceleration,
// log3 in 6-D, the 3x3 or 6x6 products) on bench_pinocchio.cpp's model.
//
// Layouts, the same values either way (STATES3: state.h's rows; STATES6: bench_pose.cpp's):
//   packed     every input a pointer into one contiguous row per state (the other harnesses);
//   scattered  every input of every state its own Eigen::VectorXd, allocated in a shuffled
//              order (fixed seed), so one call's nine inputs lie on nine unrelated heap
//              blocks, as the members of a user's controller may.
// Random states, dense SPD M, B, K (the Python side writes them); every call reads the next
// state of the ring and its output feeds a sink printed at the end.
#include <dlfcn.h>

#include <algorithm>
#include <random>

#define main bench_pinocchio_main
#include "bench_pinocchio.cpp"
#undef main

#include "pose_peer.h"

typedef void (*eq8_fn)(const double *, const double *, const double *, const double *,
                       const double *, const double *, const double *, const double *,
                       const double *, double *);

// one state's nine inputs as pointers
struct Args { const double *p[9]; };

// the sizes of the nine inputs of the cartesian (d = 3) and the pose (d = 6) eq. 8
static void sizes(int n, int d, long *sz)
{
    const long x = d == 3 ? 3 : 12, t = d;
    const long v[9] = {n, n, n, x, t, t, long(d) * d, long(d) * d, long(d) * d};
    std::copy(v, v + 9, sz);
}

struct Ring {
    std::vector<Args> packed, scattered;
    std::vector<Eigen::VectorXd> own;      // the scattered layout's blocks
    std::vector<double> rows;
    Ring(const char *path, long nstates, long len, int n, int d, unsigned seed)
    {
        rows.resize(size_t(len * nstates));
        FILE *fh = std::fopen(path, "rb");
        if (!fh || std::fread(rows.data(), sizeof(double) * len, nstates, fh) != size_t(nstates)) {
            std::fprintf(stderr, "%s: cannot read %ld states of %ld doubles\n", path, nstates, len);
            std::exit(2);
        }
        std::fclose(fh);
        long sz[9];
        sizes(n, d, sz);
        packed.resize(nstates);
        scattered.resize(nstates);
        for (long k = 0; k < nstates; k++) {
            long o = 0;
            for (int i = 0; i < 9; i++) {
                packed[k].p[i] = rows.data() + k * len + o;
                o += sz[i];
            }
        }
        std::vector<long> order(9 * nstates);
        for (long j = 0; j < 9 * nstates; j++) order[j] = j;
        std::shuffle(order.begin(), order.end(), std::mt19937(seed));
        own.resize(order.size());
        for (long j : order) {        // allocation in shuffled order
            const long k = j / 9, i = j % 9;
            own[j] = Eigen::Map<const Eigen::VectorXd>(packed[k].p[i], sz[i]);
        }
        for (long j = 0; j < 9 * nstates; j++) scattered[j / 9].p[j % 9] = own[j].data();
    }
};

static void call(eq8_fn f, const Args &a, double *out)
{
    f(a.p[0], a.p[1], a.p[2], a.p[3], a.p[4], a.p[5], a.p[6], a.p[7], a.p[8], out);
}

int main(int argc, char **argv)
{
    const bool check = argc == 9 && std::strcmp(argv[1], "check") == 0;
    if (!check && !(argc == 10 && std::strcmp(argv[1], "time") == 0)) {
        std::fprintf(stderr, "usage: %s check MODEL LIB PREFIX STATES3 STATES6 NSTATES OUT | "
                     "time MODEL LIB PREFIX STATES3 STATES6 NSTATES CALLS REPEATS\n", argv[0]);
        return 2;
    }
    Peer peer(argv[2]);
    PosePeer pp(peer);
    const int n = peer.n;
    void *lib = dlopen(argv[3], RTLD_NOW | RTLD_LOCAL);
    if (!lib) { std::fprintf(stderr, "%s\n", dlerror()); return 2; }
    const std::string prefix(argv[4]);
    eq8_fn ours[2];
    const char *fname[2] = {"_impedance_torque_cartesian", "_impedance_torque_pose"};
    for (int s = 0; s < 2; s++) {
        ours[s] = reinterpret_cast<eq8_fn>(dlsym(lib, (prefix + fname[s]).c_str()));
        if (!ours[s]) { std::fprintf(stderr, "%s: no %s%s\n", argv[3], argv[4], fname[s]); return 2; }
    }
    const long nstates = std::atol(argv[7]);
    if (nstates <= 0 || (nstates & (nstates - 1))) { std::fprintf(stderr, "NSTATES must be a power of two\n"); return 2; }
    const Ring ring[2] = {Ring(argv[5], nstates, STATE_LEN_N(n), n, 3, 1u),
                          Ring(argv[6], nstates, pp.len, n, 6, 2u)};
    std::vector<double> outv(n), sink(n, 0.0);
    double *out = outv.data();
    auto peer_call = [&](int s, const Args &a) {
        if (s == 0) pp.eq8_cartesian(a.p[0], a.p[1], a.p[2], a.p[3], a.p[4], a.p[5], a.p[6], a.p[7], a.p[8], out);
        else pp.eq8(a.p[0], a.p[1], a.p[2], a.p[3], a.p[4], a.p[5], a.p[6], a.p[7], a.p[8], out);
    };
    const char *space[2] = {"cartesian", "pose"}, *layout[2] = {"packed", "scattered"};
    if (check) {       // per space: ours packed, ours scattered, the peer scattered
        FILE *fo = std::fopen(argv[8], "wb");
        if (!fo) { std::perror(argv[8]); return 2; }
        for (int s = 0; s < 2; s++)
            for (int w = 0; w < 3; w++)
                for (long k = 0; k < nstates; k++) {
                    const Args &a = w == 0 ? ring[s].packed[k] : ring[s].scattered[k];
                    if (w < 2) call(ours[s], a, out); else peer_call(s, a);
                    std::fwrite(out, sizeof(double), n, fo);
                }
        std::fclose(fo);
        return 0;
    }
    const long calls = std::atol(argv[8]), repeats = std::atol(argv[9]), mask = nstates - 1;
    for (long r = 0; r < repeats; r++)
        for (int s = 0; s < 2; s++)
            for (int l = 0; l < 2; l++)
                for (int w = 0; w < 2; w++) {
                    const std::vector<Args> &ring_ = l == 0 ? ring[s].packed : ring[s].scattered;
                    const long m = w == 0 ? calls : std::max(1L, calls / 8);   // the peer is ~10x slower
                    const double t0 = now_ns();
                    for (long c = 0; c < m; c++) {
                        if (w == 0) call(ours[s], ring_[c & mask], out); else peer_call(s, ring_[c & mask]);
                        sink[c % n] += out[c % n];
                    }
                    const double dt = (now_ns() - t0) / double(m);
                    std::printf("%s %s %s %ld %.3f\n", space[s], layout[l], w == 0 ? "ours" : "pinocchio", r, dt);
                }
    double total = 0.0;
    for (double x : sink) total += x;
    std::fprintf(stderr, "sink %g\n", total);
    dlclose(lib);
    return 0;
}
