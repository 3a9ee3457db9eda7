// The Pinocchio C++ peers of eq. 8 composed as a Pinocchio user writes them, from separate
// input pointers (bench_pose.cpp: one contiguous state; bench_user.cpp: separately allocated
// vectors). Include after bench_pinocchio.cpp (its Peer: the model, armature, friction and
// the tool frame).
//   6-D (issue 19): tau_id = rnea(q, qd, qdd) + Dv qd + Cr sgn(qd)
//     forwardKinematics(q, qd, qdd); updateFramePlacement; getFrameVelocity and
//     getFrameClassicalAcceleration (LOCAL_WORLD_ALIGNED) -> p, R, [v; w], [a; dw]
//     computeFrameJacobian(q, LOCAL_WORLD_ALIGNED) -> J (6 x n)
//     e = [p - p0, log3(R R0^T)]
//     Ta = tau_id - J^T [M (xdd - Xdd0) + B (xd - Xd0) + K e]      (6 x 6 products)
//   3-D: Peer::impedance_torque's composition (bench_pinocchio.cpp), from pointers.
#ifndef BENCH_POSE_PEER_H
#define BENCH_POSE_PEER_H

#include <pinocchio/spatial.hpp>      // log3

using Mat6 = Eigen::Matrix<double, 6, 6, Eigen::RowMajor>;
using Vec6 = Eigen::Matrix<double, 6, 1>;

struct PosePeer {
    Peer &p;
    long len;        // bench_pose.cpp's state: q qd qdd X0[12] Xd0[6] Xdd0[6] M B K[36], 6 spare
    explicit PosePeer(Peer &peer) : p(peer), len(3 * peer.n + 138) {}
    void eq8(const double *q, const double *qd, const double *qdd, const double *X0,
             const double *Xd0_, const double *Xdd0_, const double *M_, const double *B_,
             const double *K_, double *out)
    {
        const int n = p.n;
        p.q = Eigen::Map<const Vec>(q, n);
        p.qd = Eigen::Map<const Vec>(qd, n);
        p.qdd = Eigen::Map<const Vec>(qdd, n);
        const Eigen::Map<const Vec3> p0(X0);
        const Eigen::Map<const RowMat3> R0(X0 + 3);
        const Eigen::Map<const Vec6> Xd0(Xd0_), Xdd0(Xdd0_);
        const Eigen::Map<const Mat6> M(M_), B(B_), K(K_);
        pin::rnea(p.model, p.data, p.q, p.qd, p.qdd);
        p.tau = p.data.tau + p.friction();
        pin::forwardKinematics(p.model, p.data, p.q, p.qd, p.qdd);
        pin::updateFramePlacement(p.model, p.data, p.fid);
        const pin::SE3 &oMf = p.data.oMf[p.fid];
        const pin::Motion v = pin::getFrameVelocity(p.model, p.data, p.fid, pin::LOCAL_WORLD_ALIGNED);
        const pin::Motion a = pin::getFrameClassicalAcceleration(p.model, p.data, p.fid,
                                                                 pin::LOCAL_WORLD_ALIGNED);
        pin::computeFrameJacobian(p.model, p.data, p.q, p.fid, pin::LOCAL_WORLD_ALIGNED, p.J6);
        Vec6 e, xd, xdd;
        e.head<3>() = oMf.translation() - p0;
        e.tail<3>() = pin::log3(Mat3(oMf.rotation() * R0.transpose()));
        xd << v.linear(), v.angular();
        xdd << a.linear(), a.angular();
        const Vec6 f = M * (xdd - Xdd0) + B * (xd - Xd0) + K * e;
        p.tau.noalias() -= p.J6.transpose() * f;
        Eigen::Map<Vec> o(out, n);
        o = p.tau;
    }
    void eq8(const double *s, double *out)
    {
        const int n = p.n;
        const double *x = s + 3 * n;
        eq8(s, s + n, s + 2 * n, x, x + 12, x + 18, x + 24, x + 60, x + 96, out);
    }
    // the 3-D eq. 8 of Peer::impedance_torque from separate pointers
    void eq8_cartesian(const double *q, const double *qd, const double *qdd, const double *X0_,
                       const double *Xd0_, const double *Xdd0_, const double *M_,
                       const double *B_, const double *K_, double *out)
    {
        const int n = p.n;
        p.q = Eigen::Map<const Vec>(q, n);
        p.qd = Eigen::Map<const Vec>(qd, n);
        p.qdd = Eigen::Map<const Vec>(qdd, n);
        const Vec3 X0 = Eigen::Map<const Vec3>(X0_), Xd0 = Eigen::Map<const Vec3>(Xd0_),
                   Xdd0 = Eigen::Map<const Vec3>(Xdd0_);
        const Mat3 M = Eigen::Map<const RowMat3>(M_), B = Eigen::Map<const RowMat3>(B_),
                   K = Eigen::Map<const RowMat3>(K_);
        pin::rnea(p.model, p.data, p.q, p.qd, p.qdd);
        p.tau = p.data.tau + p.friction();
        pin::forwardKinematics(p.model, p.data, p.q, p.qd, p.zero);
        pin::updateFramePlacement(p.model, p.data, p.fid);
        const Vec3 L = p.data.oMf[p.fid].translation();
        const Vec3 a = pin::getFrameClassicalAcceleration(p.model, p.data, p.fid,
                                                          pin::LOCAL_WORLD_ALIGNED).linear();
        p.jacobian();
        const Vec3 f = M * (p.J * p.qdd + a - Xdd0) + B * (p.J * p.qd - Xd0) + K * (L - X0);
        p.tau.noalias() -= p.J.transpose() * f;
        Eigen::Map<Vec> o(out, n);
        o = p.tau;
    }
};

#endif
