// The compiled search of aastar_ros: one direction of one plan, as aastar_ros/core/search.py's Search.
//
// It is a transcription of the Python reference, operation for operation: the same open-list keys
// (f, -g, tie) computed with the same floating-point operations in the same order (dot products summed
// dimension by dimension, no fused multiply-add), the same lazy edge checks and caches, the same guided and
// anchor turns, the same pauses. So both return the same path with the same counters; test/core checks it.
// The Python side (aastar_ros/core/native.py) passes the lattice it built and schedules the searches.

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/pair.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>
#include <time.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <memory>
#include <stdexcept>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

#include "interfaces.hpp"

namespace nb = nanobind;
using namespace nb::literals;

namespace aastar {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr int32_t kConnect = -1;   // row of the straight connection to a goal (core.search.CONNECT)
constexpr int32_t kNone = -2;      // no parent (the origin)

using Vec = nb::ndarray<const double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using Mat = nb::ndarray<const double, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
using IMat = nb::ndarray<const int64_t, nb::ndim<2>, nb::c_contig, nb::device::cpu>;

double monotonic_now() {
  // The clock of Python's time.perf_counter() on Linux, so deadlines compare directly.
  timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return double(ts.tv_sec) + double(ts.tv_nsec) * 1e-9;
}

bool truthy(const nb::object& value) {
  int ok = PyObject_IsTrue(value.ptr());
  if (ok < 0) throw nb::python_error();
  return ok == 1;
}

nb::object numpy_copy(const double* data, size_t rows, size_t cols, bool matrix) {
  double* copy = new double[rows * cols];
  std::memcpy(copy, data, sizeof(double) * rows * cols);
  nb::capsule owner(copy, [](void* p) noexcept { delete[] static_cast<double*>(p); });
  if (matrix) return nb::cast(nb::ndarray<nb::numpy, const double, nb::ndim<2>>(copy, {rows, cols}, owner));
  return nb::cast(nb::ndarray<nb::numpy, const double, nb::ndim<1>>(copy, {cols}, owner));
}

// Validity given as two Python callables (the core's tests, hand-built worlds).
class PyValidity final : public Validity {
 public:
  PyValidity(nb::object state, nb::object motion, int k) : state_(std::move(state)), motion_(std::move(motion)), k_(k) {}
  int visit(visitproc visit, void* arg) {
    Py_VISIT(state_.ptr());
    Py_VISIT(motion_.ptr());
    return 0;
  }
  void clear() {
    state_ = nb::object();
    motion_ = nb::object();
  }
  bool state(const double* q) override {
    nb::gil_scoped_acquire gil;
    return truthy(state_(numpy_copy(q, 1, k_, false)));
  }
  bool motion(const double* a, const double* b) override {
    nb::gil_scoped_acquire gil;
    return truthy(motion_(numpy_copy(a, 1, k_, false), numpy_copy(b, 1, k_, false)));
  }
  int dof() const override { return k_; }

 private:
  nb::object state_, motion_;
  int k_;
};

struct Entry {
  double f;
  double neg_g;
  uint64_t tie;
  double g;
  double h;
  double hp;
  int32_t node;
  int32_t from;
  int32_t row;
};

// Heap order of Python's tuples (f, -g, tie, ...): the smallest first (tie is unique within a heap).
struct Later {
  bool operator()(const Entry& a, const Entry& b) const {
    if (a.f != b.f) return a.f > b.f;
    if (a.neg_g != b.neg_g) return a.neg_g > b.neg_g;
    return a.tie > b.tie;
  }
};

void heap_push(std::vector<Entry>& heap, const Entry& e) {
  heap.push_back(e);
  std::push_heap(heap.begin(), heap.end(), Later());
}

Entry heap_pop(std::vector<Entry>& heap) {
  std::pop_heap(heap.begin(), heap.end(), Later());
  Entry e = heap.back();
  heap.pop_back();
  return e;
}

void heapify(std::vector<Entry>& heap) { std::make_heap(heap.begin(), heap.end(), Later()); }

enum class Stop { None, Pause, MaxExpansions, Timeout, Canceled };

class Search {
 public:
  Search(IMat steps, Vec costs, Mat duals_q, Mat duals, Mat dual_steps, bool exact, nb::object lattice,
         double quantum, Vec start, Mat goals, Mat goal_offs, std::vector<std::pair<int, std::vector<int64_t>>> goal_keys,
         bool connect_everywhere, Vec connect_lo, Vec connect_hi, int64_t guide_after, int guide_turns, bool reverse,
         nb::object validity, nb::object state_fn, nb::object motion_fn, nb::object guide, nb::object clock)
      : m_(int(steps.shape(0))), k_(int(steps.shape(1))), nd_(int(duals_q.shape(0))), exact_(exact),
        lattice_(std::move(lattice)), quantum_(quantum), connect_everywhere_(connect_everywhere),
        guide_after_(guide_after), cycle_(guide_turns + 1), reverse_(reverse), guide_obj_(std::move(guide)),
        clock_(std::move(clock)) {
    if (int(costs.shape(0)) != m_ || int(duals_q.shape(1)) != k_ || int(duals.shape(0)) != nd_ ||
        int(dual_steps.shape(0)) != nd_ || int(dual_steps.shape(1)) != m_ || int(start.shape(0)) != k_ ||
        int(goals.shape(1)) != k_ || goal_offs.shape(0) != goals.shape(0) || int(connect_lo.shape(0)) != k_ ||
        int(connect_hi.shape(0)) != k_)
      throw std::invalid_argument("Search: inconsistent lattice, start or goal shapes");
    steps_.assign(steps.data(), steps.data() + m_ * k_);
    costs_.assign(costs.data(), costs.data() + m_);
    duals_q_.assign(duals_q.data(), duals_q.data() + nd_ * k_);
    duals_.assign(duals.data(), duals.data() + nd_ * k_);
    dual_steps_.assign(dual_steps.data(), dual_steps.data() + nd_ * m_);
    start_.assign(start.data(), start.data() + k_);
    n_goals_ = int(goals.shape(0));
    goals_.assign(goals.data(), goals.data() + n_goals_ * k_);
    goal_offs_.assign(goal_offs.data(), goal_offs.data() + n_goals_ * k_);
    lo_.assign(connect_lo.data(), connect_lo.data() + k_);
    hi_.assign(connect_hi.data(), connect_hi.data() + k_);
    if (!validity.is_none()) {
      validity_ = static_cast<Validity*>(PyCapsule_GetPointer(validity.ptr(), kValidityCapsule));
      if (validity_ == nullptr) throw nb::python_error();
      validity_keep_ = validity;
    } else {
      owned_validity_ = std::make_unique<PyValidity>(state_fn, motion_fn, k_);
      validity_ = owned_validity_.get();
    }
    if (validity_->dof() != k_) throw std::invalid_argument("Search: the validity check has another dimension");
    has_guide_ = !guide_obj_.is_none();
    table_.assign(1024, -1);
    // Goal nodes are 0 .. n_goals - 1; lattice points follow.
    for (int i = 0; i < n_goals_; ++i) add_node(nullptr, -1);
    for (auto& [goal, key] : goal_keys) {
      if (int(key.size()) != k_) throw std::invalid_argument("Search: a goal lattice key has the wrong length");
      int32_t node = find_or_add(key.data());
      if (alias_[node] < 0) alias_[node] = goal;
    }
    scratch_d_.resize(k_);
    scratch_q_.resize(k_);
    scratch_q2_.resize(k_);
    dots_.resize(size_t(nd_) * n_goals_);
  }

  // -- results -------------------------------------------------------------------------------------------------
  bool solved() const { return goal_node_ >= 0; }
  int goal_index() const {
    if (goal_node_ < 0) throw std::runtime_error("no goal reached");
    return goal_node_;
  }
  double goal_g() const { return goal_g_; }

  // The Python objects held, for the cyclic garbage collector (a search is referenced by what its clock's monitor
  // and its guide reference in turn).
  int visit(visitproc visit, void* arg) {
    for (const nb::object* o : {&lattice_, &validity_keep_, &guide_obj_, &guide_keep_, &clock_, &poll_})
      Py_VISIT(o->ptr());
    if (owned_validity_) return owned_validity_->visit(visit, arg);
    return 0;
  }
  void clear() {
    for (nb::object* o : {&lattice_, &validity_keep_, &guide_obj_, &guide_keep_, &clock_, &poll_}) *o = nb::object();
    if (owned_validity_) owned_validity_->clear();
  }

  int64_t expansions = 0, state_checks = 0, motion_checks = 0, generated = 0;
  int64_t pause_at = -1, limit_at = -1;

  // -- one ARA* pass -------------------------------------------------------------------------------------------
  void begin(double eps) {
    std::vector<int64_t> zero(k_, 0);
    int32_t origin = find_or_add(zero.data());
    origin_ = origin;
    state_[origin] = 1;
    if (!seen_[origin]) seen_[origin] = 1;
    generated = 1;
    double h0 = kInf;
    for (int gi = 0; gi < n_goals_; ++gi) {
      const double* off = &goal_offs_[size_t(gi) * k_];
      double best = -kInf;
      bool first = true;
      for (int r = 0; r < nd_; ++r) {
        const double* y = &duals_q_[size_t(r) * k_];
        double acc = off[0] * y[0];
        for (int j = 1; j < k_; ++j) acc = acc + off[j] * y[j];
        if (first || !(best >= acc)) best = acc;   // numpy max: keep the first of equal values
        first = false;
      }
      double h = best >= 0.0 ? best : 0.0;
      if (h < h0) h0 = h;
    }
    anchor_.clear();
    guided_.clear();
    guided_active_ = false;
    incons_.clear();
    anchor_.push_back(Entry{eps * h0, 0.0, 0, 0.0, h0, h0, origin, kNone, kNone});
  }

  // Expand until the best goal's cost is <= the smallest key; return None or the reason the pass stopped.
  nb::object improve(double eps) {
    read_clock();
    Stop stop;
    {
      nb::gil_scoped_release release;
      stop = run(eps);
    }
    write_clock();
    switch (stop) {
      case Stop::None: return nb::none();
      case Stop::Pause: return nb::str("pause");
      case Stop::MaxExpansions: return nb::str("max_expansions");
      case Stop::Timeout: return nb::str("timeout");
      case Stop::Canceled: return nb::str("canceled");
    }
    return nb::none();
  }

  // The verdict of the motion from the origin to goal `goal` (in this search's direction), checked by the caller
  // before the search: the CONNECT step between them takes it instead of checking the motion again (counted as a
  // motion check when it is used, as the check it replaces).
  void know_connect(int goal, bool ok) {
    if (goal < 0 || goal >= n_goals_) throw std::invalid_argument("Search: know_connect of no such goal");
    known_.resize(size_t(n_goals_), -1);
    known_[size_t(goal)] = ok ? 1 : 0;
  }

  void reopen(double eps) {
    std::vector<Entry> live;
    live.reserve(anchor_.size() + incons_.size());
    for (const auto* list : {&anchor_, &incons_})
      for (const Entry& e : *list)
        if (e.g < g_[e.node]) live.push_back(e);
    std::vector<Entry> fresh = live;
    for (Entry& e : fresh) e.f = e.g + eps * e.h;
    heapify(fresh);
    anchor_ = std::move(fresh);
    incons_.clear();
    ++pass_;
    turn_ = 0;
    guided_.clear();
    guided_active_ = false;
    if (!has_guide_ || eps <= 1.0 || expansions < guide_after_) return;
    guided_ = live;
    for (Entry& e : guided_) e.f = e.g + eps * e.hp;
    heapify(guided_);
    guided_active_ = true;
  }

  double frontier_bound() const {
    double best = kInf;
    for (const auto* list : {&anchor_, &incons_})
      for (const Entry& e : *list)
        if (e.g < g_[e.node]) best = std::min(best, e.g + e.h);
    return best;
  }

  // (path (n, k), rows) from the origin to the best goal reached.
  std::pair<nb::object, std::vector<int>> extract() {
    if (goal_node_ < 0) throw std::runtime_error("no goal reached");
    std::vector<int32_t> nodes{goal_node_};
    std::vector<int> rows;
    int32_t node = goal_node_;
    while (parent_[node] != kNone) {
      rows.push_back(prow_[node]);
      node = parent_[node];
      nodes.push_back(node);
    }
    std::reverse(nodes.begin(), nodes.end());
    std::reverse(rows.begin(), rows.end());
    std::vector<double> path(nodes.size() * k_);
    for (size_t i = 0; i < nodes.size(); ++i) config(nodes[i], &path[i * k_]);
    std::copy(start_.begin(), start_.end(), path.begin());
    std::copy(&goals_[size_t(goal_node_) * k_], &goals_[size_t(goal_node_) * k_] + k_, path.end() - k_);
    return {numpy_copy(path.data(), nodes.size(), k_, true), rows};
  }

 private:
  // -- nodes ---------------------------------------------------------------------------------------------------
  bool is_goal(int32_t node) const { return node < n_goals_; }

  int32_t add_node(const int64_t* key, int32_t alias) {
    int32_t id = int32_t(g_.size());
    if (key != nullptr) keys_.insert(keys_.end(), key, key + k_);
    else keys_.insert(keys_.end(), size_t(k_), 0);
    g_.push_back(kInf);
    parent_.push_back(kNone);
    prow_.push_back(kNone);
    state_.push_back(-1);
    seen_.push_back(0);
    guide_val_.push_back(std::numeric_limits<double>::quiet_NaN());
    has_guide_val_.push_back(0);
    closed_.push_back(-1);
    alias_.push_back(alias);
    return id;
  }

  uint64_t hash_key(const int64_t* key) const {
    uint64_t h = 0x9E3779B97F4A7C15ULL;
    for (int j = 0; j < k_; ++j) {
      uint64_t x = uint64_t(key[j]) + 0x9E3779B97F4A7C15ULL + (h << 6) + (h >> 2);
      x ^= x >> 30;
      x *= 0xBF58476D1CE4E5B9ULL;
      x ^= x >> 27;
      x *= 0x94D049BB133111EBULL;
      x ^= x >> 31;
      h ^= x;
    }
    return h;
  }

  int32_t find_or_add(const int64_t* key) {
    if ((lattice_count_ + 1) * 2 > table_.size()) grow();
    size_t mask = table_.size() - 1;
    size_t slot = hash_key(key) & mask;
    while (true) {
      int32_t id = table_[slot];
      if (id < 0) {
        int32_t fresh = add_node(key, -1);
        table_[slot] = fresh;
        ++lattice_count_;
        return fresh;
      }
      if (std::memcmp(&keys_[size_t(id) * k_], key, sizeof(int64_t) * k_) == 0) return id;
      slot = (slot + 1) & mask;
    }
  }

  void grow() {
    std::vector<int32_t> old = std::move(table_);
    table_.assign(old.size() * 2, -1);
    size_t mask = table_.size() - 1;
    for (int32_t id : old) {
      if (id < 0) continue;
      size_t slot = hash_key(&keys_[size_t(id) * k_]) & mask;
      while (table_[slot] >= 0) slot = (slot + 1) & mask;
      table_[slot] = id;
    }
  }

  void config(int32_t node, double* out) const {
    if (is_goal(node)) {
      std::copy(&goals_[size_t(node) * k_], &goals_[size_t(node) * k_] + k_, out);
      return;
    }
    const int64_t* key = &keys_[size_t(node) * k_];
    for (int j = 0; j < k_; ++j) out[j] = start_[j] + double(key[j]) * quantum_;
  }

  bool state_valid(int32_t node) {
    if (state_[node] < 0) {
      ++state_checks;
      config(node, scratch_q_.data());
      state_[node] = validity_->state(scratch_q_.data()) ? 1 : 0;
    }
    return state_[node] == 1;
  }

  bool edge_valid(int32_t from, int32_t row, int32_t node) {
    if (!is_goal(node) && !state_valid(node)) return false;
    uint64_t width = uint64_t(m_) + uint64_t(n_goals_);
    uint64_t edge = uint64_t(from) * width + (row == kConnect ? uint64_t(m_) + uint64_t(node) : uint64_t(row));
    auto it = edges_.find(edge);
    if (it != edges_.end()) return it->second;
    ++motion_checks;
    if (row == kConnect && from == origin_ && !known_.empty() && known_[size_t(node)] >= 0) {
      bool ok = known_[size_t(node)] == 1;
      edges_.emplace(edge, ok);
      return ok;
    }
    config(from, scratch_q_.data());
    config(node, scratch_q2_.data());
    bool ok = reverse_ ? validity_->motion(scratch_q2_.data(), scratch_q_.data())
                       : validity_->motion(scratch_q_.data(), scratch_q2_.data());
    edges_.emplace(edge, ok);
    return ok;
  }

  // -- heuristic -----------------------------------------------------------------------------------------------
  // Lower bound from each successor of `key` to the nearest goal, as Lattice.successor_heuristic (min over goals).
  void successor_heuristic(const int64_t* key, double* h) {
    for (int gi = 0; gi < n_goals_; ++gi) {
      const double* off = &goal_offs_[size_t(gi) * k_];
      for (int j = 0; j < k_; ++j) scratch_d_[j] = off[j] - double(key[j]);
      double* dots = &dots_[size_t(gi) * nd_];
      for (int r = 0; r < nd_; ++r) {
        const double* y = &duals_q_[size_t(r) * k_];
        double acc = y[0] * scratch_d_[0];
        for (int j = 1; j < k_; ++j) acc = acc + y[j] * scratch_d_[j];
        dots[r] = acc;
      }
    }
    for (int i = 0; i < m_; ++i) {
      double best_goal = 0.0;
      for (int gi = 0; gi < n_goals_; ++gi) {
        const double* dots = &dots_[size_t(gi) * nd_];
        double best = dots[0] - dual_steps_[i];
        for (int r = 1; r < nd_; ++r) {
          double v = dots[r] - dual_steps_[size_t(r) * m_ + i];
          if (!(best >= v)) best = v;
        }
        double hv = best >= 0.0 ? best : 0.0;      // np.maximum(h, 0.0)
        if (gi == 0 || !(best_goal <= hv)) best_goal = hv;   // np.minimum over the goals
      }
      h[i] = best_goal;
    }
  }

  double connect_cost(const double* offset) {
    if (!exact_) {
      nb::gil_scoped_acquire gil;
      return nb::cast<double>(lattice_.attr("connect_cost")(numpy_copy(offset, 1, k_, false)));
    }
    double best = 0.0;
    for (int r = 0; r < nd_; ++r) {
      const double* y = &duals_[size_t(r) * k_];
      double acc = y[0] * offset[0];
      for (int j = 1; j < k_; ++j) acc = acc + y[j] * offset[j];
      if (r == 0 || !(best >= acc)) best = acc;
    }
    return 0.0 > best ? 0.0 : best;   // Python's max(x, 0.0)
  }

  bool in_goal_region(int gi, const int64_t* key) const {
    if (connect_everywhere_) return true;
    const double* off = &goal_offs_[size_t(gi) * k_];
    for (int j = 0; j < k_; ++j) {
      double d = off[j] - double(key[j]);
      if (!(d >= lo_[j] && d <= hi_[j])) return false;
    }
    return true;
  }

  // -- guide ---------------------------------------------------------------------------------------------------
  void resolve_guide() {
    if (guide_resolved_) return;
    guide_resolved_ = true;
    nb::gil_scoped_acquire gil;
    if (nb::hasattr(guide_obj_, "native_guide")) {
      nb::object capsule = guide_obj_.attr("native_guide")();
      if (!capsule.is_none()) {
        native_guide_ = static_cast<GuideEval*>(PyCapsule_GetPointer(capsule.ptr(), kGuideCapsule));
        if (native_guide_ == nullptr) throw nb::python_error();
        if (native_guide_->dof() != k_) throw std::invalid_argument("Search: the guide has another dimension");
        guide_keep_ = capsule;
      }
    }
  }

  void eval_guide(const std::vector<double>& configs, size_t n, double* out) {
    resolve_guide();
    if (native_guide_ != nullptr) {
      native_guide_->eval(configs.data(), n, out);
      return;
    }
    nb::gil_scoped_acquire gil;
    nb::object values = guide_obj_(numpy_copy(configs.data(), n, k_, true));
    nb::object flat = nb::module_::import_("numpy").attr("asarray")(values, "dtype"_a = "float64").attr("reshape")(-1);
    auto arr = nb::cast<Vec>(flat);
    if (arr.shape(0) != n) throw std::invalid_argument("the guide returned the wrong number of values");
    std::copy(arr.data(), arr.data() + n, out);
  }

  void add_guided(double eps) {
    std::vector<int32_t> missing;
    std::vector<uint8_t> queued(g_.size(), 0);
    for (const auto* list : {&anchor_, &incons_})
      for (const Entry& e : *list)
        if (!is_goal(e.node) && !has_guide_val_[e.node] && !queued[e.node]) {
          queued[e.node] = 1;
          missing.push_back(e.node);
        }
    if (!missing.empty()) {
      std::vector<double> configs(missing.size() * k_);
      for (size_t i = 0; i < missing.size(); ++i) config(missing[i], &configs[i * k_]);
      std::vector<double> values(missing.size());
      eval_guide(configs, missing.size(), values.data());
      for (size_t i = 0; i < missing.size(); ++i) {
        guide_val_[missing[i]] = values[i];
        has_guide_val_[missing[i]] = 1;
      }
    }
    for (auto* list : {&anchor_, &incons_})
      for (Entry& e : *list)
        if (!is_goal(e.node)) {
          double v = guide_val_[e.node];
          e.hp = v > e.h ? v : e.h;   // Python's max(h, guide)
        }
    heapify(anchor_);
    guided_ = anchor_;
    for (Entry& e : guided_) e.f = e.g + eps * e.hp;
    heapify(guided_);
    guided_active_ = true;
  }

  // -- budget --------------------------------------------------------------------------------------------------
  void read_clock() {
    nb::object deadline = clock_.attr("deadline");
    has_deadline_ = !deadline.is_none();
    deadline_ = has_deadline_ ? nb::cast<double>(deadline) : 0.0;
    poll_ = clock_.attr("poll");
    has_poll_ = !poll_.is_none();
    period_ = nb::cast<double>(clock_.attr("period"));
    next_poll_ = nb::cast<double>(clock_.attr("next_poll"));
  }

  void write_clock() { clock_.attr("next_poll") = next_poll_; }

  Stop budget_hit() {
    if (pause_at >= 0 && expansions >= pause_at) return Stop::Pause;
    if (limit_at >= 0 && expansions >= limit_at) return Stop::MaxExpansions;
    double now = monotonic_now();
    if (has_deadline_ && now >= deadline_) return Stop::Timeout;
    if (has_poll_ && now >= next_poll_) {
      next_poll_ = now + period_;
      nb::gil_scoped_acquire gil;
      if (!truthy(poll_())) return Stop::Canceled;
    }
    if (now >= next_signals_) {
      // Python runs signal handlers only between bytecodes: give them their turn (Ctrl-C, a SIGTERM handler).
      next_signals_ = now + kSignalPeriod;
      nb::gil_scoped_acquire gil;
      if (PyErr_CheckSignals() != 0) throw nb::python_error();
    }
    return Stop::None;
  }

  // -- the loop ------------------------------------------------------------------------------------------------
  Stop run(double eps) {
    bool wants_guide = has_guide_ && eps > 1.0 && !guided_active_;
    int turn = turn_;
    uint64_t tie = tie_;
    std::vector<double> h(m_), hp(m_), gvals(m_), configs;
    std::vector<int32_t> succ_nodes(m_);
    std::vector<int64_t> succ_keys(size_t(m_) * k_);
    std::vector<size_t> missing;
    std::vector<double> values;
    while (!anchor_.empty()) {
      double goal_g = goal_g_;
      if (anchor_.front().f >= goal_g || (guided_active_ && !guided_.empty() && guided_.front().f >= goal_g))
        break;
      int before = turn;
      turn = (turn + 1) % cycle_;
      bool from_guided = turn != 0 && guided_active_ && !guided_.empty();
      std::vector<Entry>& source = from_guided ? guided_ : anchor_;
      Entry entry = heap_pop(source);
      int32_t node = entry.node;
      if (entry.g >= g_[node] || closed_[node] == pass_) continue;  // stale
      Stop stop = budget_hit();
      if (stop != Stop::None) {
        heap_push(source, entry);  // not evaluated: it stays open for the bound and later passes
        tie_ = tie;
        turn_ = before;
        return stop;
      }
      if (entry.from != kNone && !edge_valid(entry.from, entry.row, node)) continue;
      g_[node] = entry.g;
      parent_[node] = entry.from;
      prow_[node] = entry.row;
      if (is_goal(node)) {
        if (entry.g < goal_g_) {
          goal_g_ = entry.g;
          goal_node_ = node;
        }
        continue;
      }
      if (wants_guide && expansions >= guide_after_) {
        wants_guide = false;
        add_guided(eps);
      }
      closed_[node] = pass_;
      ++expansions;
      const double g_new = entry.g;
      // keys_ may grow while successors are added: copy the key first.
      std::vector<int64_t> base(&keys_[size_t(node) * k_], &keys_[size_t(node) * k_] + k_);
      successor_heuristic(base.data(), h.data());
      for (int i = 0; i < m_; ++i) {
        gvals[i] = g_new + costs_[i];
        for (int j = 0; j < k_; ++j) succ_keys[size_t(i) * k_ + j] = base[j] + steps_[size_t(i) * k_ + j];
        succ_nodes[i] = find_or_add(&succ_keys[size_t(i) * k_]);
      }
      bool guide_on = guided_active_;
      if (guide_on) {
        missing.clear();
        for (int i = 0; i < m_; ++i)
          if (!has_guide_val_[succ_nodes[i]]) missing.push_back(size_t(i));
        if (!missing.empty()) {
          configs.assign(missing.size() * k_, 0.0);
          for (size_t a = 0; a < missing.size(); ++a) config(succ_nodes[missing[a]], &configs[a * k_]);
          values.assign(missing.size(), 0.0);
          eval_guide(configs, missing.size(), values.data());
          for (size_t a = 0; a < missing.size(); ++a) {
            guide_val_[succ_nodes[missing[a]]] = values[a];
            has_guide_val_[succ_nodes[missing[a]]] = 1;
          }
        }
        for (int i = 0; i < m_; ++i) {
          double v = guide_val_[succ_nodes[i]];
          hp[i] = h[i] > v ? h[i] : v;
        }
      }
      goal_g = goal_g_;
      for (int i = 0; i < m_; ++i) {
        int32_t raw = succ_nodes[i];
        int32_t snode = alias_[raw] >= 0 ? alias_[raw] : raw;
        double gi = gvals[i], hi = h[i];
        if (gi >= g_[snode] || state_[snode] == 0 || gi + hi >= goal_g) continue;
        if (!seen_[snode]) {
          seen_[snode] = 1;
          ++generated;
        }
        ++tie;
        double hpi = guide_on ? hp[i] : hi;
        Entry item{gi + eps * hi, -gi, tie, gi, hi, hpi, snode, node, i};
        if (closed_[snode] == pass_) {
          incons_.push_back(item);
          continue;
        }
        heap_push(anchor_, item);
        if (guided_active_) {
          Entry copy = item;
          copy.f = gi + eps * hpi;
          heap_push(guided_, copy);
        }
      }
      for (int gi_ = 0; gi_ < n_goals_; ++gi_) {
        if (!in_goal_region(gi_, base.data())) continue;
        config(node, scratch_q_.data());
        const double* goal = &goals_[size_t(gi_) * k_];
        for (int j = 0; j < k_; ++j) scratch_q2_[j] = goal[j] - scratch_q_[j];
        double gc = g_new + connect_cost(scratch_q2_.data());
        if (gc < goal_g) {
          ++tie;
          Entry item{gc, -gc, tie, gc, 0.0, 0.0, int32_t(gi_), node, kConnect};
          heap_push(anchor_, item);
          if (guided_active_) heap_push(guided_, item);
        }
      }
    }
    tie_ = tie;
    turn_ = turn;
    return Stop::None;
  }

  // lattice and task
  int m_, k_, nd_;
  bool exact_;
  nb::object lattice_;
  double quantum_;
  std::vector<int64_t> steps_;
  std::vector<double> costs_, duals_q_, duals_, dual_steps_, start_, goals_, goal_offs_, lo_, hi_;
  int n_goals_ = 0;
  bool connect_everywhere_;
  int64_t guide_after_;
  int cycle_;
  bool reverse_;
  // world
  Validity* validity_ = nullptr;
  nb::object validity_keep_;
  std::unique_ptr<PyValidity> owned_validity_;
  nb::object guide_obj_, guide_keep_;
  bool has_guide_ = false, guide_resolved_ = false;
  GuideEval* native_guide_ = nullptr;
  // clock (read at each improve call)
  nb::object clock_, poll_;
  bool has_deadline_ = false, has_poll_ = false;
  double deadline_ = 0.0, period_ = 0.02, next_poll_ = 0.0, next_signals_ = 0.0;
  static constexpr double kSignalPeriod = 0.02;   // s between two chances for Python's signal handlers
  // nodes
  std::vector<int64_t> keys_;
  std::vector<double> g_, guide_val_;
  std::vector<int32_t> parent_, prow_, closed_, alias_;
  std::vector<int8_t> state_;
  std::vector<uint8_t> seen_, has_guide_val_;
  std::vector<int32_t> table_;
  size_t lattice_count_ = 0;
  std::unordered_map<uint64_t, bool> edges_;
  int32_t origin_ = kNone;
  std::vector<int8_t> known_;   // per goal: the verdict of know_connect (1 valid, 0 invalid), -1 none
  // open lists
  std::vector<Entry> anchor_, guided_, incons_;
  bool guided_active_ = false;
  int32_t pass_ = 0;
  int turn_ = 0;
  uint64_t tie_ = 0;
  double goal_g_ = kInf;
  int32_t goal_node_ = -1;
  // scratch
  std::vector<double> scratch_d_, scratch_q_, scratch_q2_, dots_;
};

}  // namespace
}  // namespace aastar

namespace {

int search_traverse(PyObject* self, visitproc visit, void* arg) {
  Py_VISIT(Py_TYPE(self));
  if (!nb::inst_ready(self)) return 0;
  return nb::inst_ptr<aastar::Search>(self)->visit(visit, arg);
}

int search_clear(PyObject* self) {
  if (nb::inst_ready(self)) nb::inst_ptr<aastar::Search>(self)->clear();
  return 0;
}

PyType_Slot search_slots[] = {{Py_tp_traverse, (void*)search_traverse}, {Py_tp_clear, (void*)search_clear}, {0, nullptr}};

}  // namespace

NB_MODULE(_search, mod) {
  using aastar::Search;
  mod.doc() = "The compiled search of aastar_ros (see aastar_ros/core/native.py).";
  mod.def("monotonic_now", &aastar::monotonic_now, "The clock deadlines are compared with [s].");
  nb::class_<Search>(mod, "Search", nb::type_slots(search_slots))
      .def(nb::init<aastar::IMat, aastar::Vec, aastar::Mat, aastar::Mat, aastar::Mat, bool, nb::object, double,
                    aastar::Vec, aastar::Mat, aastar::Mat, std::vector<std::pair<int, std::vector<int64_t>>>, bool,
                    aastar::Vec, aastar::Vec, int64_t, int, bool, nb::object, nb::object, nb::object, nb::object,
                    nb::object>(),
           "steps"_a, "costs"_a, "duals_q"_a, "duals"_a, "dual_steps"_a, "exact"_a, "lattice"_a, "quantum"_a,
           "start"_a, "goals"_a, "goal_offs"_a, "goal_keys"_a, "connect_everywhere"_a, "connect_lo"_a,
           "connect_hi"_a, "guide_after"_a, "guide_turns"_a, "reverse"_a, "validity"_a.none(), "state"_a.none(),
           "motion"_a.none(), "guide"_a.none(), "clock"_a)
      .def("begin", &Search::begin, "eps"_a)
      .def("improve", &Search::improve, "eps"_a)
      .def("reopen", &Search::reopen, "eps"_a)
      .def("know_connect", &Search::know_connect, "goal"_a, "ok"_a)
      .def("frontier_bound", &Search::frontier_bound)
      .def("extract", &Search::extract)
      .def_prop_ro("solved", &Search::solved)
      .def_prop_ro("goal_index", &Search::goal_index)
      .def_prop_ro("goal_g", &Search::goal_g)
      .def_rw("pause_at", &Search::pause_at)
      .def_rw("limit_at", &Search::limit_at)
      .def_ro("expansions", &Search::expansions)
      .def_ro("state_checks", &Search::state_checks)
      .def_ro("motion_checks", &Search::motion_checks)
      .def_ro("generated", &Search::generated);
}
