// The compiled checks of aastar_ros: state and motion validity (Pinocchio + Coal) and the workspace guide.
//
// Transcriptions of aastar_ros/robot/checker.py (CollisionChecker.is_state_valid, is_motion_valid) and
// aastar_ros/robot/guide.py (WorkspaceGuide.__call__), operation for operation. The Python side builds the model
// and the collision geometry (URDF, SRDF, obstacles, pairs) and hands them over serialised, so both check the very
// same geometry; test/robot checks that both answer alike.

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>
#include <time.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include <coal/broadphase/broadphase_bruteforce.h>

#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/geometry.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/spatial/explog.hpp>
#include <pinocchio/collision/broadphase.hpp>
#include <pinocchio/collision/broadphase-manager.hpp>
#include <pinocchio/multibody/data.hpp>
#include <pinocchio/multibody/geometry.hpp>
#include <pinocchio/multibody/model.hpp>
#include <pinocchio/serialization.hpp>

#include "interfaces.hpp"

namespace nb = nanobind;
using namespace nb::literals;

namespace aastar {
namespace {

using Vec = nb::ndarray<const double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using Mat = nb::ndarray<const double, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
using Manager = pinocchio::BroadPhaseManagerTpl<coal::NaiveCollisionManager>;

double monotonic_now() {
  timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return double(ts.tv_sec) + double(ts.tv_nsec) * 1e-9;
}

// Interior sample indices 1 .. n-1 ordered coarse to fine (midpoint first), as checker._bisection_order.
std::vector<int> bisection_order(int n) {
  std::vector<int> order;
  std::vector<char> seen(size_t(n) + 1, 0);
  std::vector<std::pair<int, int>> queue{{0, n}};
  while (!queue.empty()) {
    std::vector<std::pair<int, int>> next;
    for (auto [lo, hi] : queue) {
      if (hi - lo < 2) continue;
      int mid = (lo + hi) / 2;
      if (!seen[mid]) {
        seen[mid] = 1;
        order.push_back(mid);
      }
      next.push_back({lo, mid});
      next.push_back({mid, hi});
    }
    queue = std::move(next);
  }
  return order;
}

class Checker final : public Validity {
 public:
  Checker(const std::string& model_text, const std::string& geometry_text, const std::vector<double>& margins,
          const std::vector<double>& upper_bounds, std::vector<double> lower, std::vector<double> upper,
          std::vector<double> levers, double resolution, double max_displacement)
      : margins_(margins), upper_bounds_(upper_bounds), lower_(std::move(lower)), upper_(std::move(upper)),
        levers_(std::move(levers)), resolution_(resolution), max_displacement_(max_displacement) {
    auto model = std::make_shared<pinocchio::Model>();
    model->loadFromString(model_text);
    model_ = model;
    auto geometry = std::make_shared<pinocchio::GeometryModel>();
    geometry->loadFromString(geometry_text);
    geometry_ = geometry;
    dof_ = int(model_->nq);
    if (model_->nq != model_->nv || int(lower_.size()) != dof_ || int(upper_.size()) != dof_ ||
        int(levers_.size()) != dof_)
      throw std::invalid_argument("Checker: limits and levers need one value per joint of the model");
    if (margins.size() != geometry_->collisionPairs.size() || upper_bounds.size() != margins.size())
      throw std::invalid_argument("Checker: one margin and one bound per collision pair");
    make_data();
  }

  // A checker of the same model, geometry and settings with data of its own (for another thread), counters at 0.
  Checker(const Checker& other)
      : Validity(), model_(other.model_), geometry_(other.geometry_), margins_(other.margins_),
        upper_bounds_(other.upper_bounds_), lower_(other.lower_), upper_(other.upper_), levers_(other.levers_),
        resolution_(other.resolution_), max_displacement_(other.max_displacement_), dof_(other.dof_) {
    make_data();
  }

  int dof() const override { return dof_; }
  std::shared_ptr<const pinocchio::Model> model() const { return model_; }

  bool state(const double* q) override {
    ++state_checks;
    for (int j = 0; j < dof_; ++j)
      if (q[j] < lower_[j] || q[j] > upper_[j]) return false;
    return !collides(q);
  }

  bool motion(const double* a, const double* b) override {
    ++motion_checks;
    std::vector<double> delta(dof_);
    for (int j = 0; j < dof_; ++j) delta[j] = b[j] - a[j];
    const std::vector<double>* fractions = sample_fractions(delta.data(), resolution_);
    if (fractions == nullptr) return true;
    std::vector<double> sample(dof_);
    int64_t checked = 0;
    bool hit = false;
    for (double f : *fractions) {
      for (int j = 0; j < dof_; ++j) sample[j] = a[j] + f * delta[j];
      ++checked;
      if (collides(sample.data())) {
        hit = true;
        break;
      }
    }
    state_checks += checked;
    return !hit;
  }

  // Index of the first state of qs (n x dof) that fails `state`, or -1 (each one counted as a state check).
  int64_t first_invalid(const double* qs, size_t n) {
    for (size_t i = 0; i < n; ++i)
      if (!state(qs + i * dof_)) return int64_t(i);
    return -1;
  }

  int64_t state_checks = 0, motion_checks = 0;
  double collision_time = 0.0;

 private:
  void make_data() {
    data_ = std::make_unique<pinocchio::Data>(*model_);
    gdata_ = std::make_unique<pinocchio::GeometryData>(*geometry_);
    for (size_t k = 0; k < margins_.size(); ++k) {
      gdata_->collisionRequests[k].security_margin = margins_[k];
      gdata_->collisionRequests[k].distance_upper_bound = upper_bounds_[k];
    }
    manager_ = std::make_unique<Manager>(model_.get(), geometry_.get(), gdata_.get());
    q_.resize(dof_);
  }

  bool collides(const double* q) {
    for (int j = 0; j < dof_; ++j) q_[j] = q[j];
    double t0 = monotonic_now();
    bool hit = pinocchio::computeCollisions(*model_, *data_, *manager_, q_, true);
    collision_time += monotonic_now() - t0;
    return hit;
  }

  // Fractions of the interior samples of a segment, coarse to fine, or nullptr (none), as checker._fractions.
  const std::vector<double>* sample_fractions(const double* delta, double res) {
    double largest = 0.0;
    double weighted = 0.0;
    for (int j = 0; j < dof_; ++j) {
      double size = std::fabs(delta[j]);
      if (j == 0 || size > largest) largest = size;
      weighted += size * levers_[j];
    }
    double steps = largest / res;
    if (max_displacement_ > 0.0) {
      double by_travel = weighted / max_displacement_;
      if (by_travel > steps) steps = by_travel;
    }
    int n = int(std::ceil(steps - 1e-9));
    if (n < 2) return nullptr;
    auto it = fractions_.find(n);
    if (it == fractions_.end()) {
      std::vector<double> fr;
      for (int i : bisection_order(n)) fr.push_back(double(i) / double(n));
      it = fractions_.emplace(n, std::move(fr)).first;
    }
    return &it->second;
  }

  // Read-only once built: shared by the copies, each with its own data.
  std::shared_ptr<const pinocchio::Model> model_;
  std::shared_ptr<const pinocchio::GeometryModel> geometry_;
  std::unique_ptr<pinocchio::Data> data_;
  std::unique_ptr<pinocchio::GeometryData> gdata_;
  std::unique_ptr<Manager> manager_;
  std::vector<double> margins_, upper_bounds_;
  std::vector<double> lower_, upper_, levers_;
  double resolution_, max_displacement_;
  int dof_ = 0;
  Eigen::VectorXd q_;
  std::map<int, std::vector<double>> fractions_;
};

// A Checker whose validity includes path constraints: a transcription of aastar_ros/robot/constraints.py
// (ConstrainedChecker with PathConstraints): joint bands, then orientation constraints of links (the absolute XYZ
// Euler angles or rotation-vector components of Rd^T R within tolerances), then the checker's own state check; a
// motion's interior states every `rotation_step` of summed joint motion, then the checker's motion check.
class Constrained final : public Validity {
 public:
  Constrained(const Checker& base, std::vector<int> frames, std::vector<double> inverses,
              std::vector<double> tolerances, std::vector<int> parameterizations, std::vector<double> lower,
              std::vector<double> upper, double rotation_step)
      : checker_(base), frames_(std::move(frames)), inverses_(std::move(inverses)),
        tolerances_(std::move(tolerances)), parameterizations_(std::move(parameterizations)),
        lower_(std::move(lower)), upper_(std::move(upper)), rotation_step_(rotation_step) {
    model_ = base.model();
    dof_ = base.dof();
    size_t n = frames_.size();
    if (inverses_.size() != 9 * n || tolerances_.size() != 3 * n || parameterizations_.size() != n)
      throw std::invalid_argument("Constrained: 9 rotation values, 3 tolerances and a parameterization per frame");
    if (int(lower_.size()) != dof_ || int(upper_.size()) != dof_)
      throw std::invalid_argument("Constrained: one band per joint");
    for (int f : frames_)
      if (f < 0 || f >= int(model_->nframes)) throw std::invalid_argument("Constrained: no such frame");
    if (!(rotation_step_ > 0.0)) throw std::invalid_argument("Constrained: rotation_step must be > 0");
    data_ = std::make_unique<pinocchio::Data>(*model_);
    q_.resize(dof_);
  }

  Constrained(const Constrained& other)
      : Validity(), checker_(other.checker_), model_(other.model_), frames_(other.frames_),
        inverses_(other.inverses_), tolerances_(other.tolerances_), parameterizations_(other.parameterizations_),
        lower_(other.lower_), upper_(other.upper_), rotation_step_(other.rotation_step_), dof_(other.dof_) {
    data_ = std::make_unique<pinocchio::Data>(*model_);
    q_.resize(dof_);
  }

  int dof() const override { return dof_; }

  bool satisfied(const double* q) {
    for (int j = 0; j < dof_; ++j)
      if (q[j] < lower_[j] || q[j] > upper_[j]) return false;
    if (frames_.empty()) return true;
    for (int j = 0; j < dof_; ++j) q_[j] = q[j];
    pinocchio::forwardKinematics(*model_, *data_, q_);
    const double eps = std::numeric_limits<double>::epsilon();
    for (size_t k = 0; k < frames_.size(); ++k) {
      pinocchio::updateFramePlacement(*model_, *data_, pinocchio::FrameIndex(frames_[k]));
      const Eigen::Matrix3d& r = data_->oMf[frames_[k]].rotation();
      Eigen::Matrix3d diff;
      const double* inv = &inverses_[9 * k];
      for (int i = 0; i < 3; ++i)
        for (int c = 0; c < 3; ++c) {
          double sum = 0.0;
          for (int m = 0; m < 3; ++m) sum += inv[3 * i + m] * r(m, c);
          diff(i, c) = sum;
        }
      double angles[3];
      if (parameterizations_[k] == 0) {
        double s02 = std::max(-1.0, std::min(1.0, diff(0, 2)));
        angles[1] = std::asin(s02);
        if (std::fabs(diff(0, 2)) < 1.0 - 1e-12) {
          angles[0] = std::atan2(-diff(1, 2), diff(2, 2));
          angles[2] = std::atan2(-diff(0, 1), diff(0, 0));
        } else {
          angles[0] = std::atan2(diff(2, 1), diff(1, 1));
          angles[2] = 0.0;
        }
      } else {
        Eigen::Vector3d v = pinocchio::log3(diff);
        angles[0] = v[0];
        angles[1] = v[1];
        angles[2] = v[2];
      }
      for (int a = 0; a < 3; ++a)
        if (std::fabs(angles[a]) > tolerances_[3 * k + a] + eps) return false;
    }
    return true;
  }

  bool state(const double* q) override {
    ++state_checks;
    return satisfied(q) && checker_.state(q);
  }

  bool motion(const double* a, const double* b) override {
    ++motion_checks;
    return interior(a, b) && checker_.motion(a, b);
  }

  int64_t first_invalid(const double* qs, size_t n) {
    for (size_t i = 0; i < n; ++i)
      if (!state(qs + i * dof_)) return int64_t(i);
    return -1;
  }

  int64_t base_state_checks() const { return checker_.state_checks; }
  int64_t base_motion_checks() const { return checker_.motion_checks; }
  double collision_time() const { return checker_.collision_time; }
  int64_t state_checks = 0, motion_checks = 0;

 private:
  // The interior states of a -> b at most rotation_step of summed joint motion apart (constraints.py
  // rotation_samples and ConstrainedChecker._interior_ok: the midpoint first, then the others).
  bool interior(const double* a, const double* b) {
    double total = 0.0;
    for (int j = 0; j < dof_; ++j) total += std::fabs(b[j] - a[j]);
    int n = std::max(1, int(std::ceil(total / rotation_step_ - 1e-9)));
    if (n < 2) return true;
    std::vector<double> sample(dof_), delta(dof_);
    for (int j = 0; j < dof_; ++j) delta[j] = b[j] - a[j];
    int middle = n / 2;
    auto at = [&](int k) {
      double f = double(k) / double(n);
      for (int j = 0; j < dof_; ++j) sample[j] = a[j] + f * delta[j];
      return satisfied(sample.data());
    };
    if (!at(middle)) return false;
    for (int k = 1; k < n; ++k)
      if (k != middle && !at(k)) return false;
    return true;
  }

  Checker checker_;
  std::shared_ptr<const pinocchio::Model> model_;
  std::unique_ptr<pinocchio::Data> data_;
  std::vector<int> frames_;
  std::vector<double> inverses_, tolerances_;
  std::vector<int> parameterizations_;
  std::vector<double> lower_, upper_;
  double rotation_step_;
  int dof_ = 0;
  Eigen::VectorXd q_;
};

// The tool point's route length to the goal around the obstacles, in cost units (robot/guide.py WorkspaceGuide).
class Guide final : public GuideEval {
 public:
  Guide(const std::string& model_text, int frame_id, std::vector<double> origin, double voxel, std::vector<int> shape,
        Vec distance, double scale)
      : frame_(frame_id), origin_(std::move(origin)), voxel_(voxel), shape_(std::move(shape)),
        distance_(distance.data(), distance.data() + distance.shape(0)), scale_(scale) {
    model_.loadFromString(model_text);
    if (frame_ < 0 || frame_ >= int(model_.nframes)) throw std::invalid_argument("Guide: no such frame");
    if (origin_.size() != 3 || shape_.size() != 3 ||
        distance_.size() != size_t(shape_[0]) * size_t(shape_[1]) * size_t(shape_[2]))
      throw std::invalid_argument("Guide: origin, shape and distance grid do not agree");
    data_ = std::make_unique<pinocchio::Data>(model_);
    q_.resize(model_.nq);
  }

  int dof() const override { return int(model_.nq); }

  void eval(const double* configs, std::size_t n, double* out) override {
    const int k = int(model_.nq);
    for (std::size_t i = 0; i < n; ++i) {
      for (int j = 0; j < k; ++j) q_[j] = configs[i * k + j];
      pinocchio::forwardKinematics(model_, *data_, q_);
      const auto& p = pinocchio::updateFramePlacement(model_, *data_, pinocchio::FrameIndex(frame_)).translation();
      long idx[3];
      for (int a = 0; a < 3; ++a) {
        double offset = (p[a] - origin_[a]) / voxel_;
        long v = long(std::floor(offset + 0.5));
        if (v < 0) v = 0;
        if (v > shape_[a] - 1) v = shape_[a] - 1;
        idx[a] = v;
      }
      out[i] = scale_ * distance_[(size_t(idx[0]) * shape_[1] + size_t(idx[1])) * shape_[2] + size_t(idx[2])];
    }
  }

  nb::ndarray<nb::numpy, double, nb::ndim<1>> call(Mat configs) {
    if (int(configs.shape(1)) != dof()) throw std::invalid_argument("Guide: configurations of another dimension");
    size_t n = configs.shape(0);
    double* out = new double[n];
    nb::capsule owner(out, [](void* p) noexcept { delete[] static_cast<double*>(p); });
    eval(configs.data(), n, out);
    return nb::ndarray<nb::numpy, double, nb::ndim<1>>(out, {n}, owner);
  }

 private:
  pinocchio::Model model_;
  std::unique_ptr<pinocchio::Data> data_;
  int frame_;
  std::vector<double> origin_;
  double voxel_;
  std::vector<int> shape_;
  std::vector<double> distance_;
  double scale_;
  Eigen::VectorXd q_;
};

// Which voxel centres of an n^3 grid lie outside every obstacle grown by `inflate` (robot/guide.py _inside).
// kinds: 0 box (sx, sy, sz), 1 sphere (r), 2 cylinder (r, length), 3 box of local bounds (lo xyz, hi xyz).
// rotations: 9 values row-major (local = R^T (p - t)); translations: 3 values.
nb::ndarray<nb::numpy, uint8_t, nb::ndim<3>> free_voxels(std::vector<double> origin, double voxel, int n,
                                                          std::vector<int> kinds, std::vector<std::vector<double>> params,
                                                          std::vector<std::vector<double>> rotations,
                                                          std::vector<std::vector<double>> translations, double inflate) {
  if (origin.size() != 3 || n < 1 || params.size() != kinds.size() || rotations.size() != kinds.size() ||
      translations.size() != kinds.size())
    throw std::invalid_argument("free_voxels: inconsistent grid or obstacle lists");
  size_t total = size_t(n) * n * n;
  uint8_t* out = new uint8_t[total];
  nb::capsule owner(out, [](void* p) noexcept { delete[] static_cast<uint8_t*>(p); });
  std::fill(out, out + total, uint8_t(1));
  std::vector<double> axis(n);
  for (size_t o = 0; o < kinds.size(); ++o) {
    const std::vector<double>& R = rotations[o];
    const std::vector<double>& t = translations[o];
    const std::vector<double>& prm = params[o];
    if (R.size() != 9 || t.size() != 3) throw std::invalid_argument("free_voxels: bad placement");
    for (size_t i = 0; i < size_t(n); ++i)
      for (size_t j = 0; j < size_t(n); ++j)
        for (size_t k = 0; k < size_t(n); ++k) {
          size_t flat = (i * n + j) * n + k;
          if (!out[flat]) continue;
          double d[3] = {origin[0] + voxel * double(i) - t[0], origin[1] + voxel * double(j) - t[1],
                         origin[2] + voxel * double(k) - t[2]};
          double l[3];
          for (int c = 0; c < 3; ++c) l[c] = d[0] * R[0 * 3 + c] + d[1] * R[1 * 3 + c] + d[2] * R[2 * 3 + c];
          bool inside = false;
          switch (kinds[o]) {
            case 0:
              inside = std::fabs(l[0]) <= prm[0] / 2 + inflate && std::fabs(l[1]) <= prm[1] / 2 + inflate &&
                       std::fabs(l[2]) <= prm[2] / 2 + inflate;
              break;
            case 1:
              inside = std::sqrt(l[0] * l[0] + l[1] * l[1] + l[2] * l[2]) <= prm[0] + inflate;
              break;
            case 2:
              inside = std::hypot(l[0], l[1]) <= prm[0] + inflate && std::fabs(l[2]) <= prm[1] / 2 + inflate;
              break;
            case 3:
              inside = true;
              for (int c = 0; c < 3; ++c) inside = inside && l[c] >= prm[c] - inflate && l[c] <= prm[3 + c] + inflate;
              break;
            default:
              throw std::invalid_argument("free_voxels: unknown obstacle kind");
          }
          if (inside) out[flat] = 0;
        }
  }
  return nb::ndarray<nb::numpy, uint8_t, nb::ndim<3>>(out, {size_t(n), size_t(n), size_t(n)}, owner);
}

// Route length [m] from every voxel to the nearest goal point through free voxels, 6-connected (guide.py
// WorkspaceGuide._wavefront): the voxels within clearance + 1.5 voxel of a goal are freed first.
nb::ndarray<nb::numpy, double, nb::ndim<3>> wavefront(nb::ndarray<const uint8_t, nb::ndim<3>, nb::c_contig> free,
                                                      std::vector<double> origin, double voxel, Mat goals,
                                                      double clearance) {
  const long n = long(free.shape(0));
  if (free.shape(1) != size_t(n) || free.shape(2) != size_t(n) || origin.size() != 3 || goals.shape(1) != 3)
    throw std::invalid_argument("wavefront: the grid must be n x n x n and the goals (g, 3)");
  const long p = n + 2;   // padded by a blocked border
  std::vector<uint8_t> pfree(size_t(p) * p * p, 0);
  for (long i = 0; i < n; ++i)
    for (long j = 0; j < n; ++j)
      for (long k = 0; k < n; ++k) pfree[((i + 1) * p + (j + 1)) * p + (k + 1)] = free.data()[(i * n + j) * n + k];
  const double radius = clearance + 1.5 * voxel;
  const long reach = long(std::ceil(radius / voxel)) + 1;
  std::vector<long> frontier;
  for (size_t g = 0; g < goals.shape(0); ++g) {
    const double* point = goals.data() + 3 * g;
    long src[3];
    for (int a = 0; a < 3; ++a) {
      long v = long(std::floor((point[a] - origin[a]) / voxel + 0.5));
      src[a] = std::min(std::max(v, 0L), n - 1);
    }
    for (long i = std::max(src[0] - reach, 0L); i < std::min(src[0] + reach + 1, n); ++i)
      for (long j = std::max(src[1] - reach, 0L); j < std::min(src[1] + reach + 1, n); ++j)
        for (long k = std::max(src[2] - reach, 0L); k < std::min(src[2] + reach + 1, n); ++k) {
          double d0 = origin[0] + voxel * double(i) - point[0], d1 = origin[1] + voxel * double(j) - point[1],
                 d2 = origin[2] + voxel * double(k) - point[2];
          if (std::sqrt(d0 * d0 + d1 * d1 + d2 * d2) <= radius) pfree[((i + 1) * p + (j + 1)) * p + (k + 1)] = 1;
        }
    frontier.push_back(((src[0] + 1) * p + (src[1] + 1)) * p + (src[2] + 1));
  }
  std::sort(frontier.begin(), frontier.end());
  frontier.erase(std::unique(frontier.begin(), frontier.end()), frontier.end());
  std::vector<int32_t> steps(pfree.size(), -1);
  for (long f : frontier) steps[f] = 0;
  const long offsets[6] = {1, -1, p, -p, p * p, -p * p};
  int32_t layers = 0;
  std::vector<long> next;
  while (!frontier.empty()) {
    ++layers;
    next.clear();
    for (long f : frontier)
      for (long off : offsets) {
        long nb_ = f + off;
        if (pfree[nb_] && steps[nb_] < 0) {
          steps[nb_] = layers;
          next.push_back(nb_);
        }
      }
    frontier.swap(next);
  }
  size_t total = size_t(n) * n * n;
  double* out = new double[total];
  nb::capsule owner(out, [](void* q) noexcept { delete[] static_cast<double*>(q); });
  const double unreachable = double(layers + 1) * voxel;
  for (long i = 0; i < n; ++i)
    for (long j = 0; j < n; ++j)
      for (long k = 0; k < n; ++k) {
        int32_t s_ = steps[((i + 1) * p + (j + 1)) * p + (k + 1)];
        out[(i * n + j) * n + k] = s_ >= 0 ? double(s_) * voxel : unreachable;
      }
  return nb::ndarray<nb::numpy, double, nb::ndim<3>>(out, {size_t(n), size_t(n), size_t(n)}, owner);
}

void need_dof(const Checker& c, size_t n) {
  if (int(n) != c.dof()) throw std::invalid_argument("Checker: configuration of another dimension");
}

void need_dof(const Constrained& c, size_t n) {
  if (int(n) != c.dof()) throw std::invalid_argument("Constrained: configuration of another dimension");
}

// The bindings every checker class shares (Checker, Constrained): the checks of one state, one motion and many
// states, a copy with data of its own, the Validity capsule the compiled search takes, the counters and dof.
// `copy_doc` (nothing or one docstring) goes to copy.
template <class C, class... CopyDoc>
void bind_validity(nb::class_<C>& cls, const CopyDoc&... copy_doc) {
  cls.def(
         "is_state_valid",
         [](C& c, Vec q) {
           need_dof(c, q.shape(0));
           nb::gil_scoped_release release;
           return c.state(q.data());
         },
         "q"_a)
      .def(
          "is_motion_valid",
          [](C& c, Vec a, Vec b) {
            need_dof(c, a.shape(0));
            need_dof(c, b.shape(0));
            nb::gil_scoped_release release;
            return c.motion(a.data(), b.data());
          },
          "q0"_a, "q1"_a)
      .def(
          "first_invalid",
          [](C& c, Mat qs) {
            need_dof(c, qs.shape(1));
            nb::gil_scoped_release release;
            return c.first_invalid(qs.data(), qs.shape(0));
          },
          "qs"_a)
      .def(
          "states_valid",
          [](C& c, Mat qs) {
            need_dof(c, qs.shape(1));
            size_t n = qs.shape(0);
            bool* out = new bool[n];
            nb::capsule owner(out, [](void* p) noexcept { delete[] static_cast<bool*>(p); });
            {
              nb::gil_scoped_release release;
              for (size_t i = 0; i < n; ++i) out[i] = c.state(qs.data() + i * c.dof());
            }
            return nb::ndarray<nb::numpy, bool, nb::ndim<1>>(out, {n}, owner);
          },
          "qs"_a)
      .def("copy", [](const C& c) { return new C(c); }, nb::rv_policy::take_ownership, copy_doc...)
      .def("validity_capsule",
           [](C& c) { return nb::capsule(static_cast<Validity*>(&c), kValidityCapsule); })
      .def_rw("state_checks", &C::state_checks)
      .def_rw("motion_checks", &C::motion_checks)
      .def_prop_ro("dof", &C::dof);
}

}  // namespace
}  // namespace aastar

NB_MODULE(_robot, mod) {
  using aastar::Checker;
  using aastar::Constrained;
  using aastar::Guide;
  mod.doc() = "The compiled checks of aastar_ros (see aastar_ros/robot/native_checker.py).";
  auto constrained =
      nb::class_<Constrained>(mod, "Constrained")
          .def(nb::init<const Checker&, std::vector<int>, std::vector<double>, std::vector<double>, std::vector<int>,
                        std::vector<double>, std::vector<double>, double>(),
               "checker"_a, "frames"_a, "inverses"_a, "tolerances"_a, "parameterizations"_a, "lower"_a, "upper"_a,
               "rotation_step"_a);
  aastar::bind_validity(constrained);
  constrained
      .def(
          "satisfied",
          [](Constrained& c, aastar::Vec q) {
            aastar::need_dof(c, q.shape(0));
            nb::gil_scoped_release release;
            return c.satisfied(q.data());
          },
          "q"_a)
      .def_prop_ro("base_state_checks", &Constrained::base_state_checks)
      .def_prop_ro("base_motion_checks", &Constrained::base_motion_checks)
      .def_prop_ro("collision_time", &Constrained::collision_time);
  auto checker =
      nb::class_<Checker>(mod, "Checker")
          .def(nb::init<const std::string&, const std::string&, const std::vector<double>&,
                        const std::vector<double>&, std::vector<double>, std::vector<double>, std::vector<double>,
                        double, double>(),
               "model"_a, "geometry"_a, "margins"_a, "upper_bounds"_a, "lower"_a, "upper"_a, "levers"_a,
               "resolution"_a, "max_displacement"_a);
  aastar::bind_validity(checker,
                        "A checker of the same model and geometry with data of its own (another thread), counters at 0.");
  checker.def_rw("collision_time", &Checker::collision_time);
  mod.def("free_voxels", &aastar::free_voxels, "origin"_a, "voxel"_a, "n"_a, "kinds"_a, "params"_a, "rotations"_a,
          "translations"_a, "inflate"_a);
  mod.def("wavefront", &aastar::wavefront, "free"_a, "origin"_a, "voxel"_a, "goals"_a, "clearance"_a);
  nb::class_<Guide>(mod, "Guide")
      .def(nb::init<const std::string&, int, std::vector<double>, double, std::vector<int>, aastar::Vec, double>(),
           "model"_a, "frame_id"_a, "origin"_a, "voxel"_a, "shape"_a, "distance"_a, "scale"_a)
      .def("__call__", &Guide::call, "configs"_a)
      .def("capsule", [](Guide& g) { return nb::capsule(static_cast<aastar::GuideEval*>(&g), aastar::kGuideCapsule); });
}
