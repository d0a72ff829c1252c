// The compiled distance queries of the trajectory step: transcriptions of aastar_ros/robot/clearance.py
// (Clearance.__call__) and aastar_ros/robot/trajectory.py (states_to_check), operation for operation.
//
// The Python side hands over the checker's model and collision geometry serialised (as for the compiled checks),
// with a margin and a scale per collision pair. A query's answer is the smallest (distance - margin) * scale over
// the pairs, as the Python reference computes it from pinocchio's computeDistances; here a pair is left out when a
// lower bound of its distance (the distance between the axis-aligned boxes of its two geometries) cannot beat the
// smallest value found, which changes no answer. test/robot/test_trajectory_native.py checks that both answer alike.

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <numeric>
#include <stdexcept>
#include <string>
#include <vector>

#include <pinocchio/algorithm/geometry.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/collision/distance.hpp>
#include <pinocchio/multibody/data.hpp>
#include <pinocchio/multibody/geometry.hpp>
#include <pinocchio/multibody/model.hpp>
#include <pinocchio/serialization.hpp>

namespace nb = nanobind;
using namespace nb::literals;

namespace aastar {
namespace {

using Mat = nb::ndarray<const double, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
using BoolVec = nb::ndarray<const bool, nb::ndim<1>, nb::c_contig, nb::device::cpu>;

class Clearance {
 public:
  Clearance(const std::string& model_text, const std::string& geometry_text, std::vector<double> margins,
            std::vector<double> scales, std::vector<double> lower, std::vector<double> upper)
      : margins_(std::move(margins)), scales_(std::move(scales)), lower_(std::move(lower)), upper_(std::move(upper)) {
    auto model = std::make_shared<pinocchio::Model>();
    model->loadFromString(model_text);
    auto geometry = std::make_shared<pinocchio::GeometryModel>();
    geometry->loadFromString(geometry_text);
    for (auto& go : geometry->geometryObjects) go.geometry->computeLocalAABB();
    model_ = model;
    geometry_ = geometry;
    dof_ = int(model_->nq);
    if (model_->nq != model_->nv || int(lower_.size()) != dof_ || int(upper_.size()) != dof_)
      throw std::invalid_argument("Clearance: limits need one value per joint of the model");
    if (margins_.size() != geometry_->collisionPairs.size() || scales_.size() != margins_.size())
      throw std::invalid_argument("Clearance: one margin and one scale per collision pair");
    make_data();
  }

  // Queries of the same model and geometry with data of their own (for another thread), counter at 0.
  Clearance(const Clearance& other)
      : model_(other.model_), geometry_(other.geometry_), margins_(other.margins_), scales_(other.scales_),
        lower_(other.lower_), upper_(other.upper_), dof_(other.dof_) {
    make_data();
  }

  int dof() const { return dof_; }

  double query(const double* q) {
    ++queries;
    for (int j = 0; j < dof_; ++j) {
      if (q[j] < lower_[j] || q[j] > upper_[j]) return -std::numeric_limits<double>::infinity();
      q_[j] = q[j];
    }
    if (margins_.empty()) return std::numeric_limits<double>::infinity();
    const auto& geometry = *geometry_;
    pinocchio::forwardKinematics(*model_, *data_, q_);
    pinocchio::updateGeometryPlacements(*model_, *data_, geometry, *gdata_);
    const size_t n = margins_.size();
    // World boxes of the geometries: the local box's centre placed, its half extents through |R|.
    for (size_t g = 0; g < geometry.geometryObjects.size(); ++g) {
      const auto& local = geometry.geometryObjects[g].geometry->aabb_local;
      const auto& m = gdata_->oMg[g];
      Eigen::Vector3d centre = m.act(Eigen::Vector3d(0.5 * (local.min_ + local.max_)));
      Eigen::Vector3d half = m.rotation().cwiseAbs() * Eigen::Vector3d(0.5 * (local.max_ - local.min_));
      box_min_[g] = centre - half;
      box_max_[g] = centre + half;
    }
    for (size_t k = 0; k < n; ++k) {
      const auto& pair = geometry.collisionPairs[k];
      // Distance between the two boxes: a lower bound of the geometries' distance.
      Eigen::Vector3d gap = (box_min_[pair.second] - box_max_[pair.first])
                                .cwiseMax(box_min_[pair.first] - box_max_[pair.second])
                                .cwiseMax(0.0);
      // Boxes that overlap bound nothing: the geometries may be in contact, at a negative (penetration) distance.
      double apart = gap.norm();
      bound_[k] = apart > 0.0 ? (apart - margins_[k]) * scales_[k] : -std::numeric_limits<double>::infinity();
    }
    std::iota(order_.begin(), order_.end(), size_t(0));
    std::sort(order_.begin(), order_.end(), [&](size_t a, size_t b) { return bound_[a] < bound_[b]; });
    double best = std::numeric_limits<double>::infinity();
    for (size_t k : order_) {
      if (bound_[k] >= best) break;
      double d = pinocchio::computeDistance(geometry, *gdata_, k).min_distance;
      double v = (d - margins_[k]) * scales_[k];
      if (v < best) best = v;
    }
    return best;
  }

  // As trajectory.states_to_check: the indices of `states` (n x dof) a state check must see.
  std::vector<int64_t> states_to_check(const double* states, int64_t n, double travel, const bool* forced,
                                       int64_t near_run) {
    std::vector<char> need(size_t(n), 0);
    int64_t p = 0, guess = 0;
    while (p < n) {
      int64_t a = std::min(p + guess, n - 1);
      double c = query(states + a * dof_) - 1e-6;
      int64_t k;
      if (c > 0 && std::isfinite(c))
        k = int64_t(std::floor(c / travel));
      else
        k = (c == std::numeric_limits<double>::infinity()) ? n : -1;
      if (k < 1) {
        int64_t end = std::min(n, std::max(a, p) + near_run);
        for (int64_t i = p; i < end; ++i) need[i] = 1;
        p = end;
        guess = 0;
        continue;
      }
      for (int64_t i = p; i < a - k; ++i) need[i] = 1;
      p = a + k + 1;
      guess = k;
    }
    std::vector<int64_t> out;
    for (int64_t i = 0; i < n; ++i)
      if (need[i] || (forced != nullptr && forced[i])) out.push_back(i);
    return out;
  }

  int64_t queries = 0;

 private:
  void make_data() {
    data_ = std::make_unique<pinocchio::Data>(*model_);
    gdata_ = std::make_unique<pinocchio::GeometryData>(*geometry_);
    q_.resize(dof_);
    bound_.resize(margins_.size());
    order_.resize(margins_.size());
    box_min_.resize(geometry_->geometryObjects.size());
    box_max_.resize(geometry_->geometryObjects.size());
  }

  // Read-only once built: shared by the copies, each with its own data.
  std::shared_ptr<const pinocchio::Model> model_;
  std::shared_ptr<const pinocchio::GeometryModel> geometry_;
  std::unique_ptr<pinocchio::Data> data_;
  std::unique_ptr<pinocchio::GeometryData> gdata_;
  std::vector<double> margins_, scales_, lower_, upper_;
  Eigen::VectorXd q_;
  std::vector<double> bound_;
  std::vector<Eigen::Vector3d> box_min_, box_max_;
  std::vector<size_t> order_;
  int dof_ = 0;
};

void need_dof(const Clearance& c, size_t n) {
  if (int(n) != c.dof()) throw std::invalid_argument("Clearance: configuration of another dimension");
}

}  // namespace
}  // namespace aastar

NB_MODULE(_clearance, mod) {
  using aastar::Clearance;
  mod.doc() = "The compiled distance queries of the trajectory step (see aastar_ros/robot/clearance.py).";
  nb::class_<Clearance>(mod, "Clearance")
      .def(nb::init<const std::string&, const std::string&, std::vector<double>, std::vector<double>,
                    std::vector<double>, std::vector<double>>(),
           "model"_a, "geometry"_a, "margins"_a, "scales"_a, "lower"_a, "upper"_a)
      .def(
          "__call__",
          [](Clearance& c, aastar::Mat qs) {
            aastar::need_dof(c, qs.shape(1));
            size_t n = qs.shape(0);
            double* out = new double[n];
            nb::capsule owner(out, [](void* p) noexcept { delete[] static_cast<double*>(p); });
            {
              nb::gil_scoped_release release;
              for (size_t i = 0; i < n; ++i) out[i] = c.query(qs.data() + i * c.dof());
            }
            return nb::ndarray<nb::numpy, double, nb::ndim<1>>(out, {n}, owner);
          },
          "qs"_a)
      .def(
          "states_to_check",
          [](Clearance& c, aastar::Mat states, double travel, aastar::BoolVec forced, int64_t near_run) {
            aastar::need_dof(c, states.shape(1));
            if (forced.shape(0) != states.shape(0))
              throw std::invalid_argument("Clearance.states_to_check: one forced flag per state");
            if (!(travel > 0)) throw std::invalid_argument("Clearance.states_to_check: travel must be > 0");
            std::vector<int64_t> idx;
            {
              nb::gil_scoped_release release;
              idx = c.states_to_check(states.data(), int64_t(states.shape(0)), travel, forced.data(), near_run);
            }
            int64_t* out = new int64_t[idx.size()];
            std::copy(idx.begin(), idx.end(), out);
            nb::capsule owner(out, [](void* p) noexcept { delete[] static_cast<int64_t*>(p); });
            return nb::ndarray<nb::numpy, int64_t, nb::ndim<1>>(out, {idx.size()}, owner);
          },
          "states"_a, "travel"_a, "forced"_a, "near_run"_a)
      .def("copy", [](const Clearance& c) { return new Clearance(c); }, nb::rv_policy::take_ownership,
           "Queries of the same model and geometry with data of their own (another thread), counter at 0.")
      .def_rw("queries", &Clearance::queries)
      .def_prop_ro("dof", &Clearance::dof);
}
