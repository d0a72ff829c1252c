// The compiled replay of the trajectory step: a transcription of aastar_ros/robot/trajectory.py (replay), operation
// for operation: a controller's cubic Hermite interpolation between a trajectory's points, the exact peaks of its
// velocity and acceleration per interval, its jerk, and the dense states spread by distance travelled.
// test/robot/test_trajectory_clearance.py checks that both give the same states on every bundled task and on
// generated trajectories.

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <vector>

namespace nb = nanobind;
using namespace nb::literals;

namespace {

using Vec = nb::ndarray<const double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using Mat = nb::ndarray<const double, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
using OutMat = nb::ndarray<nb::numpy, double, nb::ndim<2>>;
using OutVec = nb::ndarray<nb::numpy, double, nb::ndim<1>>;
using OutIdx = nb::ndarray<nb::numpy, int64_t, nb::ndim<1>>;

constexpr int kCells = 8;

template <typename T>
nb::ndarray<nb::numpy, T, nb::ndim<1>> vec_out(std::vector<T>&& v) {
  auto* data = new std::vector<T>(std::move(v));
  nb::capsule owner(data, [](void* p) noexcept { delete static_cast<std::vector<T>*>(p); });
  return nb::ndarray<nb::numpy, T, nb::ndim<1>>(data->data(), {data->size()}, owner);
}

OutMat mat_out(std::vector<double>&& v, size_t rows, size_t cols) {
  auto* data = new std::vector<double>(std::move(v));
  nb::capsule owner(data, [](void* p) noexcept { delete static_cast<std::vector<double>*>(p); });
  return OutMat(data->data(), {rows, cols}, owner);
}

// numpy's sum of 8 values (pairwise: eight accumulators, then added in pairs).
double sum8(const double* s) { return ((s[0] + s[1]) + (s[2] + s[3])) + ((s[4] + s[5]) + (s[6] + s[7])); }

// numpy.interp of one value on increasing xp (fp alike), as numpy computes it.
double interp(double x, const std::vector<double>& xp, const std::vector<double>& fp) {
  const size_t n = xp.size();
  if (x <= xp[0]) return fp[0];
  if (x >= xp[n - 1]) return fp[n - 1];
  // numpy: j such that xp[j] <= x < xp[j + 1]
  size_t j = size_t(std::upper_bound(xp.begin(), xp.end(), x) - xp.begin()) - 1;
  if (x == xp[j]) return fp[j];
  double slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j]);
  double r = slope * (x - xp[j]) + fp[j];
  if (std::isnan(r)) {
    r = slope * (x - xp[j + 1]) + fp[j + 1];
    if (std::isnan(r) && fp[j] == fp[j + 1]) r = fp[j];
  }
  return r;
}

nb::tuple replay(Vec times, Mat positions, Mat velocities, double max_step, Vec levers, double max_displacement) {
  const size_t n = times.shape(0);
  const size_t dof = positions.shape(1);
  if (n < 2 || positions.shape(0) != n || velocities.shape(0) != n || velocities.shape(1) != dof)
    throw std::invalid_argument("replay: times, positions and velocities of n >= 2 points");
  const bool by_travel = levers.shape(0) == dof && max_displacement > 0.0;
  if (levers.shape(0) != 0 && levers.shape(0) != dof) throw std::invalid_argument("replay: one lever per joint");
  const double* t = times.data();
  const double* p = positions.data();
  const double* v = velocities.data();
  const size_t k = n - 1;
  std::vector<double> m0(k * dof), m1(k * dof), c2(k * dof), c3(k * dof), vpeak(k * dof), apeak(k * dof),
      jerk(k * dof), steps(k * kCells);
  double edges[kCells + 1];
  const double step = 1.0 / double(kCells);
  for (int c = 0; c <= kCells; ++c) edges[c] = c == kCells ? 1.0 : double(c) * step;
  std::vector<double> bound(kCells * dof);
  for (size_t i = 0; i < k; ++i) {
    const double h = t[i + 1] - t[i];
    for (size_t j = 0; j < dof; ++j) {
      const size_t a = i * dof + j;
      const double p0 = p[i * dof + j], p1 = p[(i + 1) * dof + j];
      const double q0 = v[i * dof + j] * h, q1 = v[(i + 1) * dof + j] * h;
      const double b2 = 3.0 * (p1 - p0) - 2.0 * q0 - q1;
      const double b3 = 2.0 * (p0 - p1) + q0 + q1;
      m0[a] = q0;
      m1[a] = q1;
      c2[a] = b2;
      c3[a] = b3;
      const double s_star = b3 != 0.0 ? -b2 / (3.0 * b3) : -1.0;
      const double at_star = q0 - b2 * b2 / (3.0 * b3);
      const bool inside = s_star > 0.0 && s_star < 1.0;
      const double slope = std::max(std::max(std::fabs(q0), std::fabs(q1)), inside ? std::fabs(at_star) : 0.0);
      vpeak[a] = slope / h;
      apeak[a] = std::max(std::fabs(2.0 * b2), std::fabs(2.0 * b2 + 6.0 * b3)) / (h * h);
      jerk[a] = 6.0 * b3 / (h * h * h);
      double speed[kCells + 1];
      for (int c = 0; c <= kCells; ++c) {
        const double e = edges[c];
        speed[c] = std::fabs(q0 + e * (2.0 * b2 + 3.0 * b3 * e));
      }
      for (int c = 0; c < kCells; ++c) bound[c * dof + j] = std::max(speed[c], speed[c + 1]);
      if (inside) {
        const double clipped = std::min(std::max(s_star, 0.0), 1.0);
        const int cell = std::min(int(std::floor(clipped * kCells)), kCells - 1);
        bound[cell * dof + j] = std::max(bound[cell * dof + j], std::fabs(at_star));
      }
    }
    for (int c = 0; c < kCells; ++c) {
      double largest = bound[c * dof];
      for (size_t j = 1; j < dof; ++j) largest = std::max(largest, bound[c * dof + j]);
      double s = largest / max_step;
      if (by_travel) {
        double w = 0.0;
        for (size_t j = 0; j < dof; ++j) w += bound[c * dof + j] * levers.data()[j];
        s = std::max(s, w / max_displacement);
      }
      steps[i * kCells + c] = s / double(kCells);
    }
  }
  std::vector<int64_t> counts(k);
  for (size_t i = 0; i < k; ++i)
    counts[i] = std::max<int64_t>(1, int64_t(std::ceil(sum8(&steps[i * kCells]) - 1e-9)));
  std::vector<double> cum(k * kCells + 1), grid(k * kCells + 1);
  cum[0] = 0.0;
  for (size_t c = 0; c < k * kCells; ++c) cum[c + 1] = cum[c] + steps[c];
  for (size_t i = 0; i < k; ++i)
    for (int c = 0; c < kCells; ++c) grid[i * kCells + c] = double(i) + edges[c];
  grid[k * kCells] = double(k);
  int64_t total_states = 1;
  for (int64_t c : counts) total_states += c;
  const size_t rows = static_cast<size_t>(total_states);
  std::vector<double> out(rows * dof);
  std::vector<double> s_out(rows);
  std::vector<int64_t> interval(rows);
  for (size_t j = 0; j < dof; ++j) out[j] = p[j];
  s_out[0] = 0.0;
  interval[0] = 0;
  size_t row = 1;
  for (size_t i = 0; i < k; ++i) {
    const double start = cum[i * kCells];
    const double total = cum[(i + 1) * kCells] - start;
    for (int64_t kk = 1; kk <= counts[i]; ++kk, ++row) {
      double s;
      if (kk == counts[i]) {
        s = 1.0;
      } else {
        const double where = interp(start + total * double(kk) / double(counts[i]), cum, grid);
        s = std::min(std::max(where - double(i), 0.0), 1.0);
      }
      s_out[row] = s;
      interval[row] = int64_t(i);
      for (size_t j = 0; j < dof; ++j) {
        const size_t a = i * dof + j;
        out[row * dof + j] = kk == counts[i] ? p[(i + 1) * dof + j]
                                             : p[i * dof + j] + s * (m0[a] + s * (c2[a] + s * c3[a]));
      }
    }
  }
  return nb::make_tuple(mat_out(std::move(out), rows, dof), vec_out(std::move(interval)),
                        vec_out(std::move(s_out)), mat_out(std::move(vpeak), k, dof), mat_out(std::move(apeak), k, dof),
                        mat_out(std::move(jerk), k, dof));
}


// -- the timing: a transcription of trajectory.py (_line_phases, _corner_speeds, corner_deviation_factors,
// blend_polyline), operation for operation.

struct Phase {
  double duration, acceleration;
};

std::vector<Phase> line_phases(double sa, double sb, double length, double vmax, double amax, double tiny) {
  const double peak = std::min(vmax, std::sqrt(std::max((2.0 * amax * length + sa * sa + sb * sb) / 2.0, 0.0)));
  const double t_up = (peak - sa) / amax, t_down = (peak - sb) / amax;
  const double cruise =
      std::max(length - (peak * peak - sa * sa) / (2 * amax) - (peak * peak - sb * sb) / (2 * amax), 0.0);
  if (t_up >= tiny && t_down >= tiny) {
    if (0.0 < cruise / peak && cruise / peak < tiny) {
      const double gentle = (2 * peak * peak - sa * sa - sb * sb) / (2.0 * length);
      return {{(peak - sa) / gentle, gentle}, {(peak - sb) / gentle, -gentle}};
    }
    std::vector<Phase> out{{t_up, amax}};
    if (cruise > 0) out.push_back({cruise / peak, 0.0});
    out.push_back({t_down, -amax});
    return out;
  }
  const double top = sa >= sb ? sa : sb, low = sa >= sb ? sb : sa;
  const double ramp = (top - low) / amax;
  const double rest = length - (top * top - low * low) / (2 * amax);
  if (ramp >= tiny && top > 0 && rest / top >= tiny) {
    if (sa >= sb) return {{rest / top, 0.0}, {ramp, -amax}};
    return {{ramp, amax}, {rest / top, 0.0}};
  }
  if (sa + sb <= 0.0) return {{t_up, amax}, {t_down, -amax}};
  return {{2.0 * length / (sa + sb), (sb * sb - sa * sa) / (2.0 * length)}};
}

nb::tuple blend(Mat polyline, Vec velocity, Vec acceleration, Vec levers, Vec deviation, double tiny) {
  const size_t n = polyline.shape(0), dof = polyline.shape(1);
  if (n < 2) throw std::invalid_argument("a polyline needs at least two points and no repeated neighbours");
  const size_t m = n - 1;
  if (velocity.shape(0) != dof || acceleration.shape(0) != dof || levers.shape(0) != dof ||
      deviation.shape(0) != m - 1)
    throw std::invalid_argument("blend: limits and levers per joint, one deviation per interior corner");
  const double* p = polyline.data();
  const double* vel = velocity.data();
  const double* acc = acceleration.data();
  const double* lev = levers.data();
  std::vector<double> u(m * dof), lengths(m), v_line(m), a_line(m);
  for (size_t i = 0; i < m; ++i) {
    double sq = 0.0;
    for (size_t j = 0; j < dof; ++j) {
      const double dj = p[(i + 1) * dof + j] - p[i * dof + j];
      sq += dj * dj;
    }
    lengths[i] = std::sqrt(sq);
    if (!(lengths[i] > 0)) throw std::invalid_argument("a polyline needs at least two points and no repeated neighbours");
    double mv = 0.0, ma = 0.0;
    for (size_t j = 0; j < dof; ++j) {
      const double uj = (p[(i + 1) * dof + j] - p[i * dof + j]) / lengths[i];
      u[i * dof + j] = uj;
      mv = j == 0 ? std::fabs(uj) / vel[j] : std::max(mv, std::fabs(uj) / vel[j]);
      ma = j == 0 ? std::fabs(uj) / acc[j] : std::max(ma, std::fabs(uj) / acc[j]);
    }
    v_line[i] = 1.0 / mv;
    a_line[i] = 1.0 / ma;
  }
  std::vector<double> k(m > 1 ? m - 1 : 0), reach_cap(m + 1, 0.0);
  for (size_t c = 0; c + 1 < m; ++c) {
    double kc = 0.0, w_in = 0.0, w_out = 0.0, turn = 0.0;
    for (size_t j = 0; j < dof; ++j) {
      const double a = u[c * dof + j], b = u[(c + 1) * dof + j];
      kc = j == 0 ? std::fabs(b - a) / acc[j] : std::max(kc, std::fabs(b - a) / acc[j]);
      w_in += std::fabs(a) * lev[j];
      w_out += std::fabs(b) * lev[j];
      turn += std::fabs(b - a) * lev[j];
    }
    k[c] = kc;
    turn /= 4.0;
    const double sw = std::sqrt(w_in) + std::sqrt(w_out);
    const double sides = w_in * w_out / (sw * sw);
    const double g = std::min(turn, sides);
    const double dev = deviation.data()[c];
    const double bound = g > 0 ? dev / g : std::numeric_limits<double>::infinity();
    reach_cap[c + 1] = dev > 0 ? std::min(0.45 * std::min(lengths[c], lengths[c + 1]), bound) : 0.0;
  }
  std::vector<double> straight(m);
  for (size_t i = 0; i < m; ++i) straight[i] = lengths[i] - reach_cap[i] - reach_cap[i + 1];
  std::vector<double> x(m + 1, 0.0);
  for (size_t c = 0; c + 1 < m; ++c) {
    const double inner = reach_cap[c + 1];
    const double a = 2.0 * inner / std::max(k[c], 1e-300);
    const double b = std::pow(2.0 * inner / tiny, 2);
    const double vl = std::min(v_line[c], v_line[c + 1]);
    const double st = std::min(straight[c], straight[c + 1]) / tiny;
    x[c + 1] = std::min(std::min(a, b), std::min(vl * vl, st * st));
  }
  std::vector<double> free_(m);
  for (size_t i = 0; i < m; ++i) free_[i] = 2.0 * a_line[i] * straight[i];
  for (size_t i = m - 1; i >= 1; --i) x[i] = std::min(x[i], x[i + 1] + free_[i]);
  for (size_t i = 0; i + 1 < m; ++i) x[i + 1] = std::min(x[i + 1], x[i] + free_[i]);
  std::vector<double> speed(m + 1), blend_time(m + 1), reach(m + 1);
  for (size_t i = 0; i <= m; ++i) {
    speed[i] = std::sqrt(x[i]);
    const double kk = (i == 0 || i == m) ? 0.0 : k[i - 1];
    blend_time[i] = speed[i] > 0 ? std::max(speed[i] * kk, tiny) : 0.0;
    reach[i] = 0.5 * speed[i] * blend_time[i];
  }
  std::vector<double> times{0.0}, points(p, p + dof), vels(dof, 0.0);
  std::vector<int64_t> tags, segments;
  double t = 0.0;
  for (size_t i = 0; i < m; ++i) {
    double s = reach[i], v = speed[i];
    for (const Phase& ph : line_phases(speed[i], speed[i + 1], lengths[i] - reach[i] - reach[i + 1], v_line[i],
                                       a_line[i], tiny)) {
      s += v * ph.duration + 0.5 * ph.acceleration * ph.duration * ph.duration;
      v += ph.acceleration * ph.duration;
      t += ph.duration;
      times.push_back(t);
      const double along = std::min(s, lengths[i]);
      for (size_t j = 0; j < dof; ++j) points.push_back(p[i * dof + j] + u[i * dof + j] * along);
      for (size_t j = 0; j < dof; ++j) vels.push_back(u[i * dof + j] * std::max(v, 0.0));
      tags.push_back(-1);
      segments.push_back(int64_t(i));
    }
    const size_t last = times.size() - 1;
    for (size_t j = 0; j < dof; ++j) {
      points[last * dof + j] = p[i * dof + j] + u[i * dof + j] * (lengths[i] - reach[i + 1]);
      vels[last * dof + j] = u[i * dof + j] * speed[i + 1];
    }
    if (i + 1 < m && speed[i + 1] > 0) {
      t += blend_time[i + 1];
      times.push_back(t);
      for (size_t j = 0; j < dof; ++j) points.push_back(p[(i + 1) * dof + j] + u[(i + 1) * dof + j] * reach[i + 1]);
      for (size_t j = 0; j < dof; ++j) vels.push_back(u[(i + 1) * dof + j] * speed[i + 1]);
      tags.push_back(int64_t(i + 1));
      segments.push_back(int64_t(i));
    }
  }
  const size_t rows = times.size();
  for (size_t j = 0; j < dof; ++j) {
    points[j] = p[j];
    points[(rows - 1) * dof + j] = p[m * dof + j];
    vels[j] = 0.0;
    vels[(rows - 1) * dof + j] = 0.0;
  }
  return nb::make_tuple(vec_out(std::move(times)), mat_out(std::move(points), rows, dof),
                        mat_out(std::move(vels), rows, dof), vec_out(std::move(tags)), vec_out(std::move(segments)),
                        vec_out(std::move(speed)), vec_out(std::move(reach)));
}

}  // namespace

NB_MODULE(_trajectory, mod) {
  mod.doc() = "The compiled replay of the trajectory step (see aastar_ros/robot/trajectory.py, replay).";
  mod.def(
      "replay",
      [](Vec times, Mat positions, Mat velocities, double max_step, Vec levers, double max_displacement) {
        return replay(times, positions, velocities, max_step, levers, max_displacement);
      },
      "times"_a, "positions"_a, "velocities"_a, "max_step"_a, "levers"_a, "max_displacement"_a,
      "(positions, interval, s, velocity_peak, acceleration_peak, jerk) as trajectory.replay; levers of length 0 "
      "or max_displacement <= 0: the joint step only.");
  mod.def("blend", &blend, "polyline"_a, "velocity"_a, "acceleration"_a, "levers"_a, "deviation"_a, "min_piece"_a,
          "(times, positions, velocities, interval_corner, interval_segment, corner_speed, corner_reach) as "
          "trajectory.blend_polyline.");
}
