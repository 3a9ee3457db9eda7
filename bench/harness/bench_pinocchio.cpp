// Peer benchmark: the same functions composed from Pinocchio's algorithms (C++),
// built and run by bench/run.py against the `pin` wheel's headers and libraries.
//
//   bench_pinocchio check MODEL.txt STATES NSTATES OUT
//   bench_pinocchio time  MODEL.txt STATES NSTATES CALLS REPEATS
//
// MODEL.txt is the pinocchio.Model that `pinocchio.buildModelFromUrdf` makes of the
// generated URDF, dumped joint by joint by bench/run.py (the wheel ships no
// urdfdom headers, so the C++ side cannot parse the URDF itself); it carries the
// joint armature (= rotor inertia), the end-effector frame, gravity, Dv, Cr and
// the force estimate's w0 and lambda_max. The agreement checks compare the C++
// results with the generated code, so a mistranslated model fails loudly.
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
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <iostream>
#include <ctime>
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

struct Peer {
    pin::Model model;
    pin::Data data;
    pin::FrameIndex fid;
    Vec Dv, Cr, q, qd, qdd, zero, u;
    pin::Data::Matrix6x J6;
    Eigen::Matrix<double, 3, Eigen::Dynamic> J;
    double w0, lmax;

    explicit Peer(const char *path)
    {
        // Format (whitespace separated):
        //   njoints
        //   per joint: name type(RX|RY|RZ|RU) parent ax ay az R[9 row-major] p[3] mass c[3] I[9]
        //   frame: name parent R[9] p[3]
        //   gravity[3]  armature[NJ] Dv[NJ] Cr[NJ]  w0 lmax
        std::ifstream in(path);
        if (!in) { std::fprintf(stderr, "%s: cannot read\n", path); std::exit(2); }
        auto se3 = [&in]() {
            Eigen::Matrix3d R; Eigen::Vector3d p;
            for (int i = 0; i < 9; i++) in >> R(i / 3, i % 3);
            for (int i = 0; i < 3; i++) in >> p(i);
            return pin::SE3(R, p);
        };
        int nj = 0;
        in >> nj;
        if (nj != NJ) { std::fprintf(stderr, "%s: %d joints, harness built for %d\n", path, nj, NJ); std::exit(2); }
        for (int j = 0; j < nj; j++) {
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
        std::string fname; long fparent;
        in >> fname >> fparent;
        const pin::SE3 fplace = se3();
        fid = model.addFrame(pin::Frame(fname, fparent, fplace, pin::OP_FRAME));
        Eigen::Vector3d g;
        in >> g(0) >> g(1) >> g(2);
        model.gravity.linear(g);
        Dv.resize(NJ); Cr.resize(NJ);
        for (int i = 0; i < NJ; i++) in >> model.armature[i];
        for (int i = 0; i < NJ; i++) in >> Dv[i];
        for (int i = 0; i < NJ; i++) in >> Cr[i];
        in >> w0 >> lmax;
        if (!in) { std::fprintf(stderr, "%s: truncated model description\n", path); std::exit(2); }
        data = pin::Data(model);
        q = qd = qdd = zero = u = Vec::Zero(NJ);
        J6 = pin::Data::Matrix6x::Zero(6, NJ);
        J.resize(3, NJ);
    }
    void load(const double *s, bool with_qdd = true)
    {
        q = Eigen::Map<const Vec>(s + OFF_Q, NJ);
        qd = Eigen::Map<const Vec>(s + OFF_QD, NJ);
        if (with_qdd) qdd = Eigen::Map<const Vec>(s + OFF_QDD, NJ);
    }
    Vec friction() const { return Dv.cwiseProduct(qd) + Cr.cwiseProduct(qd.cwiseSign()); }
    void jacobian()
    {
        pin::computeFrameJacobian(model, data, q, fid, pin::LOCAL_WORLD_ALIGNED, J6);
        J = J6.topRows<3>();
    }

    void impedance_torque(const double *s, double *out)
    {
        load(s);
        const Vec3 X0 = Eigen::Map<const Vec3>(s + OFF_X0), Xd0 = Eigen::Map<const Vec3>(s + OFF_XD0),
                   Xdd0 = Eigen::Map<const Vec3>(s + OFF_XDD0);
        const Mat3 M = Eigen::Map<const RowMat3>(s + OFF_M), B = Eigen::Map<const RowMat3>(s + OFF_B),
                   K = Eigen::Map<const RowMat3>(s + OFF_K);
        Vec tau = pin::rnea(model, data, q, qd, qdd) + friction();
        pin::forwardKinematics(model, data, q, qd, zero);
        pin::updateFramePlacement(model, data, fid);
        const Vec3 L = data.oMf[fid].translation();
        const Vec3 a = pin::getFrameClassicalAcceleration(model, data, fid, pin::LOCAL_WORLD_ALIGNED).linear();
        jacobian();
        const Vec3 f = M * (J * qdd + a - Xdd0) + B * (J * qd - Xd0) + K * (L - X0);
        tau.noalias() -= J.transpose() * f;
        Eigen::Map<Vec> o(out, NJ);
        o = tau;
    }
    void inertia(const double *s, double *out)
    {
        q = Eigen::Map<const Vec>(s + OFF_Q, NJ);
        pin::crba(model, data, q);
        data.M.triangularView<Eigen::StrictlyLower>() = data.M.transpose().triangularView<Eigen::StrictlyLower>();
        Eigen::Map<Eigen::Matrix<double, NJ, NJ, Eigen::RowMajor>> o(out);
        o = data.M;
    }
    void fk(const double *s, double *out)
    {
        q = Eigen::Map<const Vec>(s + OFF_Q, NJ);
        pin::forwardKinematics(model, data, q);
        pin::updateFramePlacement(model, data, fid);
        Eigen::Map<Vec3> o(out);
        o = data.oMf[fid].translation();
    }
    void jac(const double *s, double *out)
    {
        q = Eigen::Map<const Vec>(s + OFF_Q, NJ);
        jacobian();
        Eigen::Map<Eigen::Matrix<double, 3, NJ, Eigen::RowMajor>> o(out);
        o = J;
    }
    void jdot_qd(const double *s, double *out)
    {
        load(s, false);
        pin::forwardKinematics(model, data, q, qd, zero);
        Eigen::Map<Vec3> o(out);
        o =
            pin::getFrameClassicalAcceleration(model, data, fid, pin::LOCAL_WORLD_ALIGNED).linear();
    }
    void force_estimate(const double *s, double *out)
    {
        load(s);
        const Vec ta = Eigen::Map<const Vec>(s + OFF_TAU, NJ);
        const Vec text = pin::rnea(model, data, q, qd, qdd) + friction() - ta;
        jacobian();
        Mat3 A = J * J.transpose();
        const double w = std::sqrt(std::fmax(A.determinant(), 0.0));
        const double g = std::fmax(0.0, 1.0 - w / w0);
        A.diagonal().array() += lmax * lmax * g * g;
        const Vec3 Fe = A.ldlt().solve(J * text);
        Eigen::Map<Vec3> o(out);
        o = Fe;
        out[3] = w < w0 ? 1.0 : 0.0;
        out[4] = w;
    }
    void forward_dynamics(const double *s, double *out)
    {
        load(s, false);
        const Vec ta = Eigen::Map<const Vec>(s + OFF_TAU, NJ);
        const Vec3 Fe = Eigen::Map<const Vec3>(s + OFF_FE);
        jacobian();
        u = ta + J.transpose() * Fe - friction();
        Eigen::Map<Vec> o(out, NJ);
        o = pin::aba(model, data, q, qd, u);
    }
};

typedef void (Peer::*method)(const double *, double *);
struct entry { const char *name; method fn; int nout; };
static const entry table[] = {
    {"impedance_torque_cartesian", &Peer::impedance_torque, NJ},
    {"inertia", &Peer::inertia, NJ * NJ},
    {"fk_cartesian", &Peer::fk, 3},
    {"jacobian_cartesian", &Peer::jac, 3 * NJ},
    {"jdot_qd_cartesian", &Peer::jdot_qd, 3},
    {"force_estimate_cartesian", &Peer::force_estimate, 5},
    {"forward_dynamics_cartesian", &Peer::forward_dynamics, NJ},
};
static const int NTABLE = sizeof table / sizeof table[0];

static double now_ns()
{
    timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return double(ts.tv_sec) * 1e9 + double(ts.tv_nsec);
}

int main(int argc, char **argv)
{
    const bool check = argc == 6 && std::strcmp(argv[1], "check") == 0;
    if (!check && !(argc == 7 && std::strcmp(argv[1], "time") == 0)) {
        std::fprintf(stderr, "usage: %s check MODEL STATES NSTATES OUT | time MODEL STATES NSTATES CALLS REPEATS\n", argv[0]);
        return 2;
    }
    Peer peer(argv[2]);
    const long nstates = std::atol(argv[4]);
    if (nstates <= 0 || (nstates & (nstates - 1))) { std::fprintf(stderr, "NSTATES must be a power of two\n"); return 2; }
    std::vector<double> states(size_t(STATE_LEN) * nstates);
    FILE *fh = std::fopen(argv[3], "rb");
    if (!fh || std::fread(states.data(), sizeof(double) * STATE_LEN, nstates, fh) != size_t(nstates)) {
        std::fprintf(stderr, "%s: cannot read %ld states\n", argv[3], nstates);
        return 2;
    }
    std::fclose(fh);
    double out[OUT_MAX + 1] = {0};
    if (check) {
        FILE *fo = std::fopen(argv[5], "wb");
        if (!fo) { std::perror(argv[5]); return 2; }
        for (int f = 0; f < NTABLE; f++)
            for (long k = 0; k < nstates; k++) {
                (peer.*table[f].fn)(&states[size_t(STATE_LEN) * k], out);
                std::fwrite(out, sizeof(double), table[f].nout, fo);
            }
        std::fclose(fo);
        return 0;
    }
    const long calls = std::atol(argv[5]), repeats = std::atol(argv[6]), mask = nstates - 1;
    double sink = 0.0;
    for (int f = 0; f < NTABLE; f++)
        for (long k = 0; k < nstates; k++) {
            (peer.*table[f].fn)(&states[size_t(STATE_LEN) * k], out);
            sink += out[0];
        }
    for (long r = 0; r < repeats; r++)
        for (int f = 0; f < NTABLE; f++) {
            const method fn = table[f].fn;
            const int last = table[f].nout - 1;
            const double t0 = now_ns();
            for (long k = 0; k < calls; k++) {
                (peer.*fn)(&states[size_t(STATE_LEN) * (k & mask)], out);
                sink += out[0] + out[last];
            }
            const double t1 = now_ns();
            std::printf("%s %ld %.4f\n", table[f].name, r, (t1 - t0) / double(calls));
        }
    std::printf("sink 0 %.17g\n", sink);
    return 0;
}
