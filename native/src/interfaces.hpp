// The two interfaces through which the compiled search sees the world, shared by the modules _search and _robot.
// A module hands an implementation to another as a PyCapsule named by the constants below.
#pragma once

#include <cstddef>

namespace aastar {

// Validity of states and of straight motions between two valid states (the search's two callables).
// Implementations must not need the Python GIL.
struct Validity {
  virtual ~Validity() = default;
  virtual bool state(const double* q) = 0;
  virtual bool motion(const double* from, const double* to) = 0;
  virtual int dof() const = 0;
};

// An estimate of the cost to go for n configurations (row-major n x dof), written to out[0..n).
struct GuideEval {
  virtual ~GuideEval() = default;
  virtual void eval(const double* configs, std::size_t n, double* out) = 0;
  virtual int dof() const = 0;
};

constexpr const char* kValidityCapsule = "aastar_native.Validity";
constexpr const char* kGuideCapsule = "aastar_native.GuideEval";

}  // namespace aastar
