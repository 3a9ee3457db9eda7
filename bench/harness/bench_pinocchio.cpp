// Peer benchmark: the same functions composed from Pinocchio's algorithms (C++),
// built and run by bench/run.py against the `pin` wheel's headers and libraries.
//
//   bench_pinocchio check MODEL.txt STATES NSTATES OUT
//   bench_pinocchio time  MODEL.txt STATES NSTATES CALLS REPEATS [NAME...]
//
// ONE build serves every arm: the joint count comes from MODEL.txt at run time and every
// joint-sized quantity is an Eigen dynamic-size object (the state layout is state.h's
// STATE_*(n) macros). Pinocchio's own algorithms are dynamic-size anyway (the wheel's
// libpinocchio_default is instantiated for Eigen::Dynamic), so this costs Pinocchio
// nothing; all work buffers are members sized once, so no call allocates.
//
// MODEL.txt is a pinocchio.Model built in Python by bench/run.py and dumped joint by joint
// (the wheel ships no urdfdom headers, so the C++ side cannot parse a URDF itself): for the
// UR5 and the Panda the model `pinocchio.buildModelFromUrdf` makes of the ORIGINAL URDF
// (the Panda reduced with its finger joints locked at 0), for the other arms the one made
// of the URDF the generator exports. It carries the joint armature (= rotor inertia), the
// tool frame, gravity, Dv, Cr, the Coulomb model (sign, or tanh with its velocity) and the
// force estimate's w0 and lambda_max. The agreement
// checks compare the C++ results with the generated code, so a mistranslated model fails
// loudly.
//
// Same input ring buffer (state.h), same output order and the same timing loop as
// bench_generated.c. The rotor inertia is Pinocchio's joint armature (rnea, crba and
// aba include it); viscous and Coulomb friction are added by hand, as those
// algorithms do not use the URDF <dynamics> tags.
//
// Eq. 8 (factored form), as a Pinocchio user would write it:
//   tau_id = rnea(q, qd, qdd) + Dv qd + Cr sgn(qd)
//   forwardKinematics(q, qd, 0); updateFramePlacement  -> L, Jdot qd (classical acceleration)
//   computeFrameJacobian(q, LOCAL_WORLD_ALIGNED)        -> J (linear rows)
//   Ta = tau_id - J^T [M (J qdd + Jdot qd - Xdd0) + B (J qd - Xd0) + K (L - X0)]
// The force estimate follows the generated code's definition (README): damped least
// squares on J J^T, or on J^T J for arms of fewer than 3 joints.
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <fstream>
#include <iostream>
#include <string>
#include <vector>

#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/multibody.hpp>

extern "C" {
#include "state.h"
}

namespace pin = pinocchio;
using Vec = Eigen::VectorXd;
using Mat3 = Eigen::Matrix3d;
using Vec3 = Eigen::Vector3d;
using RowMat3 = Eigen::Matrix<double, 3, 3, Eigen::RowMajor>;
using RowMatX = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using RowMat3X = Eigen::Matrix<double, 3, Eigen::Dynamic, Eigen::RowMajor>;

struct Peer {
    int n = 0;
    long off_q, off_qd, off_qdd, off_x0, off_xd0, off_xdd0, off_m, off_b, off_k, off_tau, off_fe;
    pin::Model model;
    pin::Data data;
    pin::FrameIndex fid;
    Vec Dv, Cr, q, qd, qdd, zero, u, tau;
    pin::Data::Matrix6x J6;
    Eigen::Matrix<double, 3, Eigen::Dynamic> J;
    double w0, lmax, vt;
    bool use_tanh;

    explicit Peer(const char *path)
    {
        // Format (whitespace separated):
        //   njoints
        //   per joint: name type(RX|RY|RZ|RU) parent ax ay az R[9 row-major] p[3] mass c[3] I[9]
        //   frame: name parent R[9] p[3]
        //   gravity[3]  armature[n] Dv[n] Cr[n]  w0 lmax  coulomb(sign|tanh) tanh_velocity
        std::ifstream in(path);
        if (!in) { std::fprintf(stderr, "%s: cannot read\n", path); std::exit(2); }
        auto se3 = [&in]() {
            Eigen::Matrix3d R; Eigen::Vector3d p;
            for (int i = 0; i < 9; i++) in >> R(i / 3, i % 3);
            for (int i = 0; i < 3; i++) in >> p(i);
            return pin::SE3(R, p);
        };
        in >> n;
        if (!in || n < 1 || n > 64) { std::fprintf(stderr, "%s: bad joint count\n", path); std::exit(2); }
        for (int j = 0; j < n; j++) {
            std::string name, type; long parent; Eigen::Vector3d axis;
            in >> name >> type >> parent >> axis(0) >> axis(1) >> axis(2);
            const pin::SE3 placement = se3();
            double mass; Eigen::Vector3d c; Eigen::Matrix3d I;
            in >> mass >> c(0) >> c(1) >> c(2);
            for (int i = 0; i < 9; i++) in >> I(i / 3, i % 3);
            pin::JointIndex id;
            if (type == "RX") id = model.addJoint(parent, pin::JointModelRX(), placement, name);
            else if (type == "RY") id = model.addJoint(parent, pin::JointModelRY(), placement, name);
            else if (type == "RZ") id = model.addJoint(parent, pin::JointModelRZ(), placement, name);
            else id = model.addJoint(parent, pin::JointModelRevoluteUnaligned(axis), placement, name);
            model.addJointFrame(id);
            model.appendBodyToJoint(id, pin::Inertia(mass, c, I), pin::SE3::Identity());
            model.addBodyFrame(name + "_body", id);
        }
        if (model.nq != n || model.nv != n) { std::fprintf(stderr, "%s: nq %d, nv %d != %d joints\n", path, model.nq, model.nv, n); std::exit(2); }
        std::string fname; long fparent;
        in >> fname >> fparent;
        const pin::SE3 fplace = se3();
        fid = model.addFrame(pin::Frame(fname, fparent, fplace, pin::OP_FRAME));
        Eigen::Vector3d g;
        in >> g(0) >> g(1) >> g(2);
        model.gravity.linear(g);
        Dv.resize(n); Cr.resize(n);
        for (int i = 0; i < n; i++) in >> model.armature[i];
        for (int i = 0; i < n; i++) in >> Dv[i];
        for (int i = 0; i < n; i++) in >> Cr[i];
        std::string coulomb;
        in >> w0 >> lmax >> coulomb >> vt;
        use_tanh = coulomb == "tanh";
        if (!use_tanh && coulomb != "sign") { std::fprintf(stderr, "%s: coulomb model %s\n", path, coulomb.c_str()); std::exit(2); }
        if (!in) { std::fprintf(stderr, "%s: truncated model description\n", path); std::exit(2); }
        data = pin::Data(model);
        q = qd = qdd = zero = u = tau = fr = Vec::Zero(n);
        J6 = pin::Data::Matrix6x::Zero(6, n);
        J.resize(3, n);
        off_q = STATE_OFF_Q(n); off_qd = STATE_OFF_QD(n); off_qdd = STATE_OFF_QDD(n);
        off_x0 = STATE_OFF_X0(n); off_xd0 = STATE_OFF_XD0(n); off_xdd0 = STATE_OFF_XDD0(n);
        off_m = STATE_OFF_M(n); off_b = STATE_OFF_B(n); off_k = STATE_OFF_K(n);
        off_tau = STATE_OFF_TAU(n); off_fe = STATE_OFF_FE(n);
    }
    void load(const double *s, bool with_qdd = true)
    {
        q = Eigen::Map<const Vec>(s + off_q, n);
        qd = Eigen::Map<const Vec>(s + off_qd, n);
        if (with_qdd) qdd = Eigen::Map<const Vec>(s + off_qdd, n);
    }
    // Dv qd + Cr sgn(qd), or the smooth Cr tanh(qd / vt), into fr (no allocation)
    Vec fr;
    const Vec &friction()
    {
        if (use_tanh) fr = Dv.cwiseProduct(qd) + Cr.cwiseProduct((qd / vt).array().tanh().matrix());
        else fr = Dv.cwiseProduct(qd) + Cr.cwiseProduct(qd.cwiseSign());
        return fr;
    }
    void jacobian()
    {
        pin::computeFrameJacobian(model, data, q, fid, pin::LOCAL_WORLD_ALIGNED, J6);
        J = J6.topRows<3>();
    }

    void impedance_torque(const double *s, double *out)
    {
        load(s);
        const Vec3 X0 = Eigen::Map<const Vec3>(s + off_x0), Xd0 = Eigen::Map<const Vec3>(s + off_xd0),
                   Xdd0 = Eigen::Map<const Vec3>(s + off_xdd0);
        const Mat3 M = Eigen::Map<const RowMat3>(s + off_m), B = Eigen::Map<const RowMat3>(s + off_b),
                   K = Eigen::Map<const RowMat3>(s + off_k);
        pin::rnea(model, data, q, qd, qdd);
        tau = data.tau + friction();
        pin::forwardKinematics(model, data, q, qd, zero);
        pin::updateFramePlacement(model, data, fid);
        const Vec3 L = data.oMf[fid].translation();
        const Vec3 a = pin::getFrameClassicalAcceleration(model, data, fid, pin::LOCAL_WORLD_ALIGNED).linear();
        jacobian();
        const Vec3 f = M * (J * qdd + a - Xdd0) + B * (J * qd - Xd0) + K * (L - X0);
        tau.noalias() -= J.transpose() * f;
        Eigen::Map<Vec> o(out, n);
        o = tau;
    }
    void inertia(const double *s, double *out)
    {
        q = Eigen::Map<const Vec>(s + off_q, n);
        pin::crba(model, data, q);
        data.M.triangularView<Eigen::StrictlyLower>() = data.M.transpose().triangularView<Eigen::StrictlyLower>();
        Eigen::Map<RowMatX> o(out, n, n);
        o = data.M;
    }
    void fk(const double *s, double *out)
    {
        q = Eigen::Map<const Vec>(s + off_q, n);
        pin::forwardKinematics(model, data, q);
        pin::updateFramePlacement(model, data, fid);
        Eigen::Map<Vec3> o(out);
        o = data.oMf[fid].translation();
    }
    void jac(const double *s, double *out)
    {
        q = Eigen::Map<const Vec>(s + off_q, n);
        jacobian();
        Eigen::Map<RowMat3X> o(out, 3, n);
        o = J;
    }
    void jdot_qd(const double *s, double *out)
    {
        load(s, false);
        pin::forwardKinematics(model, data, q, qd, zero);
        Eigen::Map<Vec3> o(out);
        o = pin::getFrameClassicalAcceleration(model, data, fid, pin::LOCAL_WORLD_ALIGNED).linear();
    }
    void force_estimate(const double *s, double *out)
    {
        load(s);
        pin::rnea(model, data, q, qd, qdd);
        u = data.tau + friction() - Eigen::Map<const Vec>(s + off_tau, n);
        jacobian();
        double w;
        Vec3 Fe;
        if (n >= 3) {
            // (J J^T + lambda^2 I) Fe = J tau_ext, w = sqrt(det J J^T)
            Mat3 A = J * J.transpose();
            w = std::sqrt(std::fmax(A.determinant(), 0.0));
            const double g = std::fmax(0.0, 1.0 - w / w0);
            A.diagonal().array() += lmax * lmax * g * g;
            Fe = A.ldlt().solve(J * u);
        } else {
            // fewer than 3 joints: Fe = J (J^T J + lambda^2 I)^-1 tau_ext, w = sqrt(det J^T J)
            Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 2, 2> A = J.transpose() * J;
            w = std::sqrt(std::fmax(A.determinant(), 0.0));
            const double g = std::fmax(0.0, 1.0 - w / w0);
            A.diagonal().array() += lmax * lmax * g * g;
            const Eigen::Matrix<double, Eigen::Dynamic, 1, 0, 2, 1> y = A.ldlt().solve(u);
            Fe = J * y;
        }
        Eigen::Map<Vec3> o(out);
        o = Fe;
        out[3] = w < w0 ? 1.0 : 0.0;
        out[4] = w;
    }
    void forward_dynamics(const double *s, double *out)
    {
        load(s, false);
        const Vec3 Fe = Eigen::Map<const Vec3>(s + off_fe);
        jacobian();
        u = Eigen::Map<const Vec>(s + off_tau, n) - friction();
        u.noalias() += J.transpose() * Fe;
        Eigen::Map<Vec> o(out, n);
        o = pin::aba(model, data, q, qd, u);
    }
};

typedef void (Peer::*method)(const double *, double *);
enum Size { N, NN, THREE, THREE_N, FIVE };
struct entry { const char *name; method fn; Size size; };
static const entry table[] = {
    {"impedance_torque_cartesian", &Peer::impedance_torque, N},
    {"inertia", &Peer::inertia, NN},
    {"fk_cartesian", &Peer::fk, THREE},
    {"jacobian_cartesian", &Peer::jac, THREE_N},
    {"jdot_qd_cartesian", &Peer::jdot_qd, THREE},
    {"force_estimate_cartesian", &Peer::force_estimate, FIVE},
    {"forward_dynamics_cartesian", &Peer::forward_dynamics, N},
};
static const int NTABLE = sizeof table / sizeof table[0];

static int nout(Size s, int n)
{
    switch (s) {
    case N: return n;
    case NN: return n * n;
    case THREE: return 3;
    case THREE_N: return 3 * n;
    default: return 5;
    }
}

static bool selected(const char *name, int argc, char **argv)
{
    if (argc <= 7) return true;
    for (int i = 7; i < argc; i++)
        if (std::strcmp(argv[i], name) == 0) return true;
    return false;
}

static double now_ns()
{
    timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return double(ts.tv_sec) * 1e9 + double(ts.tv_nsec);
}

int main(int argc, char **argv)
{
    const bool check = argc == 6 && std::strcmp(argv[1], "check") == 0;
    if (!check && !(argc >= 7 && std::strcmp(argv[1], "time") == 0)) {
        std::fprintf(stderr, "usage: %s check MODEL STATES NSTATES OUT | time MODEL STATES NSTATES CALLS REPEATS [NAME...]\n", argv[0]);
        return 2;
    }
    Peer peer(argv[2]);
    const int n = peer.n;
    const long len = STATE_LEN_N(n);
    const long nstates = std::atol(argv[4]);
    if (nstates <= 0 || (nstates & (nstates - 1))) { std::fprintf(stderr, "NSTATES must be a power of two\n"); return 2; }
    std::vector<double> states(size_t(len) * nstates);
    FILE *fh = std::fopen(argv[3], "rb");
    if (!fh || std::fread(states.data(), sizeof(double) * len, nstates, fh) != size_t(nstates)) {
        std::fprintf(stderr, "%s: cannot read %ld states of %ld doubles\n", argv[3], nstates, len);
        return 2;
    }
    std::fclose(fh);
    std::vector<double> outv(STATE_OUT_MAX(n) + 1, 0.0);
    double *out = outv.data();
    if (check) {
        FILE *fo = std::fopen(argv[5], "wb");
        if (!fo) { std::perror(argv[5]); return 2; }
        for (int f = 0; f < NTABLE; f++)
            for (long k = 0; k < nstates; k++) {
                (peer.*table[f].fn)(&states[size_t(len) * k], out);
                std::fwrite(out, sizeof(double), nout(table[f].size, n), fo);
            }
        std::fclose(fo);
        return 0;
    }
    const long calls = std::atol(argv[5]), repeats = std::atol(argv[6]), mask = nstates - 1;
    double sink = 0.0;
    for (int f = 0; f < NTABLE; f++)
        for (long k = 0; selected(table[f].name, argc, argv) && k < nstates; k++) {
            (peer.*table[f].fn)(&states[size_t(len) * k], out);
            sink += out[0];
        }
    for (long r = 0; r < repeats; r++)
        for (int f = 0; f < NTABLE; f++) {
            if (!selected(table[f].name, argc, argv)) continue;
            const method fn = table[f].fn;
            const int last = nout(table[f].size, n) - 1;
            const double t0 = now_ns();
            for (long k = 0; k < calls; k++) {
                (peer.*fn)(&states[size_t(len) * (k & mask)], out);
                sink += out[0] + out[last];
            }
            const double t1 = now_ns();
            std::printf("%s %ld %.4f\n", table[f].name, r, (t1 - t0) / double(calls));
        }
    std::printf("sink 0 %.17g\n", sink);
    return 0;
}
