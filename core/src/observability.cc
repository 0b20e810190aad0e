#include "observability.h"

#include <Eigen/Eigenvalues>
#include <cmath>
#include <cstdio>
#include <limits>

#include "solvers.h"

namespace radalign::core::internal {

// Column-normalised normal matrix N~ = D N D, D = diag(N)^-1/2.
StatusOr<Conditioning> Condition(const ParameterMatrix& h, const Columns& cols,
                                 const FitOptions& options) {
  const double refuse_condition = options.refuse_condition;
  const int n = cols.count;
  Conditioning c;
  ParameterVector d(n);
  for (int j = 0; j < n; ++j) {
    if (!(h(j, j) > 0.0) || !std::isfinite(h(j, j))) {
      return Status::FailedPrecondition(
          std::string("parameters: ") + std::string(ParameterName(cols.list[j])) +
          " is not observable: it does not change the residuals (zero Jacobian column)");
    }
    d[j] = 1.0 / std::sqrt(h(j, j));
  }
  const ParameterMatrix normalised = d.asDiagonal() * h * d.asDiagonal();
  const Eigen::SelfAdjointEigenSolver<ParameterMatrix> eig(normalised);
  const ParameterVector lambda = eig.eigenvalues();
  const double lambda_max = lambda[n - 1];
  c.condition = lambda[0] > 0.0 ? lambda_max / lambda[0] : kInf;
  // The weak directions: those refused, or the weakest one.
  std::array<bool, kParameterCount> involved{};
  for (int e = 0; e < n; ++e) {
    const bool weak = !(lambda[e] * refuse_condition > lambda_max);
    if (e > 0 && !weak) break;
    const ParameterVector v = eig.eigenvectors().col(e);
    const double v_max = v.cwiseAbs().maxCoeff();
    for (int j = 0; j < n; ++j) {
      if (std::abs(v[j]) >= options.dependent_component * v_max) involved[j] = true;
    }
    if (e == 0) {
      for (int j = 0; j < n; ++j) {
        if (std::abs(v[j]) < options.direction_component * v_max) continue;
        char buf[64];
        std::snprintf(buf, sizeof buf, "%s%+.2f %s", c.direction.empty() ? "" : " ", v[j] / v_max,
                      std::string(ParameterName(cols.list[j])).c_str());
        c.direction += buf;
      }
    }
  }
  for (int j = 0; j < n; ++j) {
    if (involved[j]) c.dependent.push_back(cols.list[j]);
  }
  return c;
}

Status CheckObservability(const Conditioning& c, const FitOptions& options,
                          std::vector<std::string>* warnings) {
  char buf[512];
  if (!(c.condition <= options.refuse_condition)) {
    std::snprintf(buf, sizeof buf,
                  "parameters %s are not jointly observable: condition number %.3g of the "
                  "column-normalised normal matrix (refused above %.3g); near-null direction %s",
                  NameList(c.dependent).c_str(), c.condition, options.refuse_condition,
                  c.direction.c_str());
    return Status::FailedPrecondition(buf);
  }
  if (c.condition > options.warn_condition) {
    std::snprintf(buf, sizeof buf,
                  "weakly observable: condition number %.3g of the column-normalised normal "
                  "matrix (warned above %.3g); weakest direction %s, involving %s",
                  c.condition, options.warn_condition, c.direction.c_str(),
                  NameList(c.dependent).c_str());
    warnings->push_back(buf);
  }
  return Status::Ok();
}

Status CheckFourthRotation(const Columns& cols, const Conditioning& c) {
  if (!(cols.has(Parameter::kEpsilon) && cols.has(Parameter::kTau) && cols.has(Parameter::kBetaA) &&
        cols.has(Parameter::kEpsilonA))) {
    return Status::Ok();
  }
  char buf[512];
  std::snprintf(buf, sizeof buf,
                "parameters EPSILON, TAU, BETA_A, EPSILON_A are not jointly observable: "
                "EPSILON_A with EPSILON, TAU and BETA_A is a fourth rotation (three "
                "independent angles span every rotation); condition number %.3g, near-null "
                "direction %s",
                c.condition, c.direction.c_str());
  return Status::FailedPrecondition(buf);
}

}  // namespace radalign::core::internal
