// The compiled loops of a straight tool move (aastar_ros/robot/cartesian.py, CartesianPlanner): the steps' joint
// solutions (solve: Newton steps on the link's Jacobian, each step continuing the previous one), the link's
// positions at many configurations (positions) and the thinning's chord test (chord_far).
//
// Transcriptions of the Python reference, operation for operation (the same Pinocchio calls); the Python side
// hands over the serialised model and the link's frame, so both move the very same model. Only the 6 x 6 linear
// solve differs (Eigen's LU with partial pivoting for LAPACK's): the solutions agree to rounding;
// test/robot/test_cartesian.py checks that both answer alike.

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>

#include <cmath>
#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Dense>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/multibody/data.hpp>
#include <pinocchio/multibody/model.hpp>
#include <pinocchio/serialization.hpp>
#include <pinocchio/spatial/explog.hpp>

namespace nb = nanobind;
using namespace nb::literals;

namespace aastar {
namespace {

using Vec = nb::ndarray<const double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using Mat = nb::ndarray<const double, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
using Out2 = nb::ndarray<nb::numpy, double, nb::ndim<2>>;

Out2 owned(double* out, size_t rows, size_t cols) {
  nb::capsule owner(out, [](void* p) noexcept { delete[] static_cast<double*>(p); });
  return Out2(out, {rows, cols}, owner);
}

class Cartesian {
 public:
  Cartesian(const std::string& model_text, int frame_id) : frame_(frame_id) {
    model_.loadFromString(model_text);
    if (frame_ < 0 || frame_ >= int(model_.nframes)) throw std::invalid_argument("Cartesian: no such frame");
    data_ = std::make_unique<pinocchio::Data>(model_);
    dof_ = int(model_.nq);
  }

  int dof() const { return dof_; }

  // CartesianPlanner.solve: rows of `rotations` (n x 9, row-major 3 x 3) and `translations` (n x 3) are the steps'
  // poses; returns the start and the solutions up to the first step that does not converge ((m + 1) x dof).
  Out2 solve(Vec start, Mat rotations, Mat translations, double ptol2, double otol2, int iterations) {
    need(start.shape(0) == size_t(dof_), "start");
    const size_t n = rotations.shape(0);
    need(rotations.shape(1) == 9 && translations.shape(0) == n && translations.shape(1) == 3, "targets");
    const int k = dof_;
    double* out = new double[(n + 1) * size_t(k)];
    size_t m = 0;
    {
      nb::gil_scoped_release release;
      Eigen::VectorXd previous(k), guess = Eigen::VectorXd::Zero(k), x(k);
      for (int j = 0; j < k; ++j) out[j] = previous[j] = start.data()[j];
      for (size_t i = 0; i < n; ++i) {
        Eigen::Matrix3d r;
        const double* rp = rotations.data() + 9 * i;
        r << rp[0], rp[1], rp[2], rp[3], rp[4], rp[5], rp[6], rp[7], rp[8];
        const double* tp = translations.data() + 3 * i;
        const pinocchio::SE3 target(r, Eigen::Vector3d(tp[0], tp[1], tp[2]));
        if (!step(previous, guess, target, ptol2, otol2, iterations, x)) break;
        ++m;
        for (int j = 0; j < k; ++j) out[m * size_t(k) + j] = x[j];
        guess = x - previous;
        previous = x;
      }
    }
    // The rows past the last solution are never read (the array is m + 1 rows long).
    return owned(out, m + 1, size_t(k));
  }

  // CartesianPlanner.positions: the link's position at each row of qs (n x 3).
  Out2 positions(Mat qs) {
    need(qs.shape(1) == size_t(dof_), "qs");
    const size_t n = qs.shape(0);
    double* out = new double[n * 3];
    {
      nb::gil_scoped_release release;
      Eigen::VectorXd q(dof_);
      for (size_t i = 0; i < n; ++i) {
        for (int j = 0; j < dof_; ++j) q[j] = qs.data()[i * dof_ + j];
        const Eigen::Vector3d p = at(q);
        for (int a = 0; a < 3; ++a) out[3 * i + a] = p[a];
      }
    }
    return owned(out, n, 3);
  }

  // CartesianPlanner._chord_ok's distance test: is the link, at q0 + f d for each f of `fractions`, farther than
  // `deviation` from the segment a-b?
  bool chord_far(Vec q0, Vec d, Vec fractions, Vec a, Vec b, double deviation) {
    need(q0.shape(0) == size_t(dof_) && d.shape(0) == size_t(dof_), "q0, d");
    need(a.shape(0) == 3 && b.shape(0) == 3, "a, b");
    nb::gil_scoped_release release;
    const double ax[3] = {b.data()[0] - a.data()[0], b.data()[1] - a.data()[1], b.data()[2] - a.data()[2]};
    const double length2 = ax[0] * ax[0] + ax[1] * ax[1] + ax[2] * ax[2];
    Eigen::VectorXd q(dof_);
    double farthest = 0.0;
    for (size_t i = 0; i < fractions.shape(0); ++i) {
      const double f = fractions.data()[i];
      for (int j = 0; j < dof_; ++j) q[j] = q0.data()[j] + f * d.data()[j];
      const Eigen::Vector3d p = at(q);
      double rel[3], gap2 = 0.0;
      for (int c = 0; c < 3; ++c) rel[c] = p[c] - a.data()[c];
      double t = 0.0;
      if (length2 != 0.0) {
        t = (rel[0] * ax[0] + rel[1] * ax[1] + rel[2] * ax[2]) / length2;
        t = std::min(std::max(t, 0.0), 1.0);
      }
      for (int c = 0; c < 3; ++c) {
        const double g = length2 == 0.0 ? rel[c] : p[c] - (a.data()[c] + t * ax[c]);
        gap2 += g * g;
      }
      if (gap2 > farthest) farthest = gap2;
    }
    return std::sqrt(farthest) > deviation;
  }

 private:
  static void need(bool ok, const char* what) {
    if (!ok) throw std::invalid_argument(std::string("Cartesian: wrong shape of ") + what);
  }

  Eigen::Vector3d at(const Eigen::VectorXd& q) {
    pinocchio::forwardKinematics(model_, *data_, q);
    return pinocchio::updateFramePlacement(model_, *data_, pinocchio::FrameIndex(frame_)).translation();
  }

  // CartesianPlanner._step: Newton steps from q + guess; false if they do not converge within `iterations`.
  bool step(const Eigen::VectorXd& q, const Eigen::VectorXd& guess, const pinocchio::SE3& target, double ptol2,
            double otol2, int iterations, Eigen::VectorXd& x) {
    x = q + guess;
    const bool square = dof_ == 6;
    pinocchio::Data::Matrix6x jac(6, dof_);
    for (int k = 0; k <= iterations; ++k) {
      pinocchio::forwardKinematics(model_, *data_, x);
      const pinocchio::SE3& placement = pinocchio::updateFramePlacement(model_, *data_, pinocchio::FrameIndex(frame_));
      const Eigen::Matrix<double, 6, 1> error = pinocchio::log6(placement.actInv(target)).toVector();
      const double lin = error[0] * error[0] + error[1] * error[1] + error[2] * error[2];
      const double ang = error[3] * error[3] + error[4] * error[4] + error[5] * error[5];
      if (lin <= ptol2 && ang <= otol2) return true;
      if (k == iterations) return false;
      pinocchio::computeJointJacobians(model_, *data_, x);
      jac.setZero();
      pinocchio::getFrameJacobian(model_, *data_, pinocchio::FrameIndex(frame_), pinocchio::LOCAL, jac);
      Eigen::VectorXd dq;
      bool solved = false;
      if (square) {
        Eigen::PartialPivLU<Eigen::MatrixXd> lu(jac);
        const auto& u = lu.matrixLU();
        bool singular = false;
        for (int i = 0; i < 6; ++i) singular = singular || u(i, i) == 0.0;
        if (!singular) {
          dq = lu.solve(error);
          solved = true;
        }
      }
      if (!solved) {   // a singular or non-square Jacobian: damped least squares
        const Eigen::Matrix<double, 6, 6> damped =
            jac * jac.transpose() + 1e-8 * Eigen::Matrix<double, 6, 6>::Identity();
        dq = jac.transpose() * damped.partialPivLu().solve(error);
      }
      x = x + dq;
      if (!x.allFinite()) return false;
    }
    return false;
  }

  pinocchio::Model model_;
  std::unique_ptr<pinocchio::Data> data_;
  int frame_;
  int dof_ = 0;
};

}  // namespace
}  // namespace aastar

NB_MODULE(_cartesian, mod) {
  using aastar::Cartesian;
  mod.doc() = "The compiled loops of a straight tool move (see aastar_ros/robot/cartesian.py, CartesianPlanner).";
  nb::class_<Cartesian>(mod, "Cartesian")
      .def(nb::init<const std::string&, int>(), "model_text"_a, "frame_id"_a,
           "The planner's loops on the serialised model for the link of frame `frame_id`.")
      .def_prop_ro("dof", &Cartesian::dof)
      .def("solve", &Cartesian::solve, "start"_a, "rotations"_a, "translations"_a, "ptol2"_a, "otol2"_a,
           "iterations"_a,
           "Return the start and the steps' joint solutions, each continuing the previous, up to the first step "
           "whose Newton steps do not converge (CartesianPlanner.solve).")
      .def("positions", &Cartesian::positions, "qs"_a, "Return the link's position at each row of qs.")
      .def("chord_far", &Cartesian::chord_far, "q0"_a, "d"_a, "fractions"_a, "a"_a, "b"_a, "deviation"_a,
           "Return whether the link at q0 + f d, for any f of fractions, is farther than deviation from the "
           "segment a-b.");
}
