// The reported uncertainty of a position-space fit (fit.h "Uncertainty"): the sandwich for raw
// plots without a noise model, and the raw noise propagated through the declared smoother for
// smoothed tracks. Both linearise the estimate: theta^ solves sum_k w_k J_k^T r_k = 0, so an error
// d_k in sample k moves it by -H^-1 sum_k w_k J_k^T dr_k, H = sum_k w_k J_k^T J_k.
#pragma once

#include <span>
#include <vector>

#include "bias_model_internal.h"
#include "cost_models.h"
#include "radalign/core/fit.h"
#include "radalign/core/tracker.h"

namespace radalign::core::internal {

struct Uncertainty {
  UncertaintyMethod method = UncertaintyMethod::kNone;
  ParameterMatrix covariance;  // zero-sized for kNone
};

// The declared smoother needs track `track` stamped on every sample, >= 2 samples, strictly
// increasing; the first break with its SampleLocation (status.h).
Status CheckSmootherStamps(std::span<const double> time_s, std::size_t samples, std::size_t track);

// At the estimate theta of a position-space fit with `loss` (the scale as used), the method
// options.samples calls for: kSandwich for kRaw (HC1: times 3n / (3n - P)), kSmootherPropagation
// for a declared smoother with its noise, kNone otherwise. Polls options.stop_requested.
Uncertainty PositionSpaceUncertainty(const Orientation& nominal, std::span<const FitTrack> tracks,
                                     const Columns& cols, const FullBias& theta,
                                     const FitOptions& options, const LossFunction& loss);

// The paper's three angles for the Monte Carlo's report times: sums over the samples that do not
// depend on the estimate, from which the sandwich (raw plots) and the propagation through the
// forward filter (with the filter's own gains) follow at any estimate in O(1). Both are what
// PositionSpaceUncertainty gives for the tracks cut at that time, up to the gains' linearisation
// point. The scores are linear in u = [vec(a a^T); vec(b a^T)] and the filter's error terms in
// vec(sum a (D H e)^T), with coefficients that carry the estimate (uncertainty.cc).
class PaperUncertaintySums {
 public:
  explicit PaperUncertaintySums(std::size_t tracks) : s_(tracks, S::Zero()) {}
  void AddRaw(const Biconic& z, const Vec3& reference_m);
  // Entry j of track i's forward pass, in order (j = 0 first).
  void AddFiltered(std::size_t i, const FilterPass& pass, std::size_t j,
                   const MeasurementNoise& noise);
  // H = the Gauss-Newton normal matrix at the estimate (NormalMatrix).
  Mat3 SandwichCovariance(const Orientation& nominal, const AngleBias& bias, const Mat3& h) const;
  Mat3 PropagatedCovariance(const Orientation& nominal, const AngleBias& bias, const Mat3& h) const;

 private:
  using S = Eigen::Matrix<double, 9, 6>;
  Eigen::Matrix<double, 18, 18> raw_ = Eigen::Matrix<double, 18, 18>::Zero();
  double residuals_ = 0.0;
  Eigen::Matrix<double, 9, 9> v_ = Eigen::Matrix<double, 9, 9>::Zero();
  std::vector<S> s_;  // per track: Cov(its share of vec Z, its filter's current error)
};

// The RTS smoother's linearisation over a forward pass, reusable for every prefix of it (the
// smoother over [0, T] has the same gains for every T): P x 3 influences B_j of the first
// b.size() entries give Cov(sum_j B_j ds_j).
class RtsPropagation {
 public:
  using Influence = Eigen::Matrix<double, Eigen::Dynamic, 3, 0, kParameterCount, 3>;
  RtsPropagation(const FilterPass& pass, const MeasurementNoise& noise);
  ParameterMatrix Covariance(std::span<const Influence> b) const;

 private:
  using Mat6 = Eigen::Matrix<double, 6, 6>;
  Eigen::Matrix3d plot_covariance_;
  Mat6 first_covariance_;
  std::vector<Eigen::Matrix<double, 6, 3>> gain_;    // K_j
  std::vector<Mat6> transition_;                     // A_j = (I - K_j H) F_j
  std::vector<Mat6> smoother_gain_, smoother_rest_;  // C_j, I - C_j F_{j+1}
  std::vector<Mat6> process_;                        // Q_j
};

// The smoothed tracks' uncertainty at theta through each track's RtsPropagation (the Monte Carlo,
// which has the filter's passes): as PositionSpaceUncertainty for kRtsSmoother.
Uncertainty RtsUncertainty(const Orientation& nominal, std::span<const FitTrack> tracks,
                           std::span<const RtsPropagation* const> propagation, const Columns& cols,
                           const FullBias& theta, const LossFunction& loss);

// Sets covariance, stddev and the method in *out; with kNone they are zero and the correlation is
// left as the route made it (from the Gauss-Newton matrix).
void ApplyUncertainty(const Uncertainty& u, FitSummary* out);

}  // namespace radalign::core::internal
