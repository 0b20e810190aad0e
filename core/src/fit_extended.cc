// The extended model's route of core::Fit (fit.h): the moments (position space) and the sample
// model, observability at the start, the solver (with an automatic loss scale, twice), then the
// report sample by sample and the uncertainty at the estimate.
#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "cost_models.h"
#include "fit_report.h"
#include "fit_routes.h"
#include "observability.h"
#include "solvers.h"

namespace radalign::core::internal {
namespace {

std::string Format(const char* fmt, double a) {
  char buf[64];
  std::snprintf(buf, sizeof buf, fmt, a);
  return buf;
}

// The cost models of one fit: the moments (position space), track by track, and the samples.
struct Models {
  Mat3 w0;
  std::vector<Moments> track_moments;
  std::unique_ptr<MomentModel> moments;
  std::unique_ptr<SampleModel> samples;
  Linearisation start;  // of the squared cost at options.initial, unit weights

  const CostModel& Squared() const {
    return moments ? static_cast<const CostModel&>(*moments)
                   : static_cast<const CostModel&>(*samples);
  }
};

// One pass for the moments (position space), track by track: they serve the squared loss's
// solvers, the observability test and the RMS before; the sample model serves the rest.
Models MakeModels(const Orientation& nominal, const Columns& cols, const Data& data,
                  const FitOptions& options) {
  Models m;
  m.w0 = SiteToAntenna(AnglesOf(nominal, options.initial)).transpose();
  if (!options.noise.has_value()) {
    Moments total = Moments::Zero();
    for (std::size_t i = 0; i < data.tracks.size(); ++i) {
      m.track_moments.push_back(ReduceMoments(data, m.w0, i));
      total += m.track_moments.back();
    }
    m.moments = std::make_unique<MomentModel>(nominal, cols, m.w0, total);
  }
  m.samples = std::make_unique<SampleModel>(nominal, cols, data, options.noise, LossFunction{});
  m.start.f = m.Squared().Linearize(options.initial, &m.start.g, &m.start.h);
  return m;
}

// Observability at the start, with unit weights.
Status CheckStart(const Models& m, const Columns& cols, const FitOptions& options,
                  FitSummary* out) {
  StatusOr<Conditioning> c = Condition(m.start.h, cols, options);
  if (!c.ok()) return c.status();
  if (const Status s = CheckFourthRotation(cols, *c); !s.ok()) return s;
  return CheckObservability(*c, options, &out->warnings);
}

// The solver, with an automatic scale twice (the scale from the start, then from that estimate).
StatusOr<Solution> Solve(const Orientation& nominal, const Columns& cols, const Data& data,
                         const Models& m, const FitOptions& options, LossFunction* loss,
                         FitSummary* out) {
  const bool use_moments = m.moments && options.loss == Loss::kSquared;
  const CostModel& model = use_moments ? static_cast<const CostModel&>(*m.moments)
                                       : static_cast<const CostModel&>(*m.samples);
  const double scale_floor = ScaleFloor(options.noise.has_value(), data.reference_rms_m);
  const bool automatic = options.loss != Loss::kSquared && !(options.loss_scale > 0.0);
  FullBias theta = options.initial;
  Solution solved;
  for (int round = 0; round < (automatic ? 2 : 1); ++round) {
    if (automatic) {
      loss->scale = AutomaticScale(ResidualNorms(*m.samples, nominal, data, theta), scale_floor);
    }
    m.samples->set_loss(*loss);
    const bool at_start = round == 0 && options.loss == Loss::kSquared;
    StatusOr<Solution> s = Status::Internal("no solver ran");
    if (options.solver == Solver::kClosedForm) {
      s = SolveClosedForm(nominal, cols, theta, m.moments->moments(), m.w0);
    } else if (options.solver == Solver::kLevenbergMarquardt) {
      s = LevenbergMarquardt(model, cols, theta, options, at_start ? &m.start : nullptr);
    } else {
      // Scaled variables from the Gauss-Newton diagonal at the start (see SolveNelderMead),
      // floored at 1 mm (or 1e-3 standard deviations) per sample for a start at the optimum.
      const double f_start = at_start ? m.start.f : model.Cost(theta);
      const double misfit = std::sqrt(std::max(f_start, 1e-6 * static_cast<double>(data.samples)));
      ParameterVector scale(cols.count);
      for (int j = 0; j < cols.count; ++j) scale[j] = misfit / std::sqrt(m.start.h(j, j));
      s = SolveNelderMead(model, cols, theta, scale, options);
    }
    if (!s.ok()) return s.status();
    solved = std::move(s).value();
    theta = solved.theta;
    out->evaluations += solved.evaluations;
    out->iterations += solved.iterations;
    out->termination = solved.termination;
  }
  if (!theta.allFinite()) return Status::Internal("the solver returned a non-finite estimate");
  return solved;
}

// Sample by sample at the estimate (and at the start, where no moments give it): position
// residuals always, whitened ones in measurement space, and the norms that the weights read.
// Returns the norms; sets the tracks, the RMS and the measurement-space cost before.
std::vector<double> ReportResiduals(const Orientation& nominal, const Columns& cols,
                                    const Data& data, const Models& m, const FitOptions& options,
                                    const LossFunction& loss, const FullBias& theta,
                                    double* cost_before, FitSummary* out) {
  const bool measurement = options.noise.has_value();
  const ModelPoint m_before = MakeModelPoint(nominal, options.initial);
  const ModelPoint m_after = MakeModelPoint(nominal, theta);
  out->tracks.resize(data.tracks.size());
  std::vector<double> norms;
  norms.reserve(static_cast<std::size_t>(data.samples));
  double before_m2 = 0.0, after_m2 = 0.0, before_n = 0.0, after_n = 0.0;
  const CMatrix c_before = m.moments ? m.moments->C(m_before) : CMatrix::Zero();
  for (std::size_t i = 0; i < data.tracks.size(); ++i) {
    const FitTrack& t = data.tracks[i];
    TrackResidual& tr = out->tracks[i];
    double track_before = 0.0, track_after = 0.0;
    if (options.include_residuals) tr.residual_m.reserve(t.radar.size());
    if (m.moments) track_before = ((c_before * m.track_moments[i]).cwiseProduct(c_before)).sum();
    for (std::size_t k = 0; k < t.radar.size(); ++k) {
      PollStop(data.stop, k);
      const Vec3& p = data.direction[i][k];
      const Vec3& v = data.Velocity(i, k);
      const Vec3& acc = data.Acceleration(i, k);
      const Vec3 r1 =
          PositionResidual(m_after, cols, p, t.radar[k].range_m, t.reference_m[k], v, acc, nullptr);
      track_after += r1.squaredNorm();
      if (options.include_residuals) tr.residual_m.push_back(r1);
      if (measurement) {
        track_before += PositionResidual(m_before, cols, p, t.radar[k].range_m, t.reference_m[k], v,
                                         acc, nullptr)
                            .squaredNorm();
        const double e0 = m.samples->Residual(m_before, i, k, nullptr).squaredNorm();
        const double e1 = m.samples->Residual(m_after, i, k, nullptr).squaredNorm();
        before_n += e0;
        after_n += e1;
        *cost_before += loss.Rho(e0);
        norms.push_back(std::sqrt(e1));
      } else {
        norms.push_back(r1.norm());
      }
    }
    tr.target_id = t.target_id;
    tr.samples = static_cast<std::int64_t>(t.radar.size());
    tr.rms_before_m = Rms(std::max(track_before, 0.0), static_cast<double>(tr.samples));
    tr.rms_after_m = Rms(track_after, static_cast<double>(tr.samples));
    before_m2 += track_before;
    after_m2 += track_after;
  }
  const double n_samples = static_cast<double>(data.samples);
  out->rms_before_m = Rms(std::max(before_m2, 0.0), n_samples);
  out->rms_after_m = Rms(after_m2, n_samples);
  if (measurement) {
    out->rms_normalised_before = Rms(before_n, 3.0 * n_samples);
    out->rms_normalised_after = Rms(after_n, 3.0 * n_samples);
  }
  return norms;
}

// Uncertainty and conditioning at the estimate: LM's last linearisation is there already.
void ReportUncertainty(const Columns& cols, const CostModel& model, const Solution& solved,
                       const FitOptions& options, const std::vector<double>& norms,
                       const LossFunction& loss, FitSummary* out) {
  double sum_w = 0.0, sum_wq = 0.0;
  for (const double r : norms) {
    const double w = loss.Weight(r * r);
    sum_w += w;
    sum_wq += w * r * r;
  }
  ParameterVector g;
  ParameterMatrix h;
  if (solved.linearised) {
    h = solved.h;
    out->cost_after = solved.cost;
  } else {
    out->cost_after = model.Linearize(solved.theta, &g, &h);
  }
  if (StatusOr<Conditioning> c = Condition(h, cols, options); c.ok()) {
    out->condition_number = c->condition;
  } else {
    out->condition_number = kInf;
  }
  const ParameterMatrix inverse = h.ldlt().solve(ParameterMatrix::Identity(cols.count, cols.count));
  if (options.noise.has_value()) {
    out->covariance = inverse;
  } else {
    const double dof = 3.0 * sum_w - cols.count;
    out->covariance = (dof > 0.0 ? sum_wq / dof : 0.0) * inverse;
  }
  out->correlation = Correlation(out->covariance);
  for (int j = 0; j < cols.count; ++j) {
    out->stddev[Index(cols.list[j])] = std::sqrt(std::max(out->covariance(j, j), 0.0));
  }
}

std::string ExtendedMessage(const FitOptions& options, const LossFunction& loss,
                            const FitSummary& s) {
  char buf[512];
  std::snprintf(buf, sizeof buf,
                "%s (%s space, %s loss%s): %s after %d iterations, %d evaluations; RMS %.3f m "
                "-> %.3f m over %lld samples; condition %.3g; %zu outliers, %zu tracks flagged",
                SolverName(options.solver, false), s.measurement_space ? "measurement" : "position",
                LossName(options.loss),
                options.loss == Loss::kSquared ? "" : Format(", scale %.4g", loss.scale).c_str(),
                std::string(TerminationName(s.termination)).c_str(), s.iterations, s.evaluations,
                s.rms_before_m, s.rms_after_m, static_cast<long long>(s.samples),
                s.condition_number, s.outliers.size(), s.flagged_tracks.size());
  return buf;
}

}  // namespace

StatusOr<FitSummary> FitExtendedRoute(const Orientation& nominal, std::span<const FitTrack> tracks,
                                      const Columns& cols, const FitOptions& options) {
  const FitClock::time_point start = FitClock::now();
  if (options.solver == Solver::kClosedForm) {
    if (const Status s = ClosedFormApplies(cols, options); !s.ok()) return s;
  }
  const bool timed =
      cols.has(Parameter::kTimeBias) || options.initial[Index(Parameter::kTimeBias)] != 0.0;
  StatusOr<Data> prepared = Prepare(tracks, timed);
  if (!prepared.ok()) return prepared.status();
  prepared->stop = &options.stop_requested;
  const Data& data = *prepared;
  if (3 * data.samples <= cols.count) {
    return Status::FailedPrecondition("fewer residuals (" + std::to_string(3 * data.samples) +
                                      ") than parameters (" + std::to_string(cols.count) + ")");
  }
  FitSummary out;
  out.extended_report = true;
  out.parameters = cols.list;
  out.solver = options.solver;
  out.loss = options.loss;
  out.measurement_space = options.noise.has_value();
  out.samples = data.samples;
  const Models m = MakeModels(nominal, cols, data, options);
  if (const Status s = CheckStart(m, cols, options, &out); !s.ok()) return s;

  LossFunction loss{options.loss, options.loss_scale};
  StatusOr<Solution> solved = Solve(nominal, cols, data, m, options, &loss, &out);
  if (!solved.ok()) return solved.status();
  const FullBias& theta = solved->theta;
  out.value = theta;
  out.corrected = AnglesOf(nominal, theta);
  out.loss_scale = options.loss == Loss::kSquared ? 0.0 : loss.scale;

  double cost_before = 0.0;
  const std::vector<double> norms =
      ReportResiduals(nominal, cols, data, m, options, loss, theta, &cost_before, &out);
  // Weights: the fit's loss, or for the squared loss the Cauchy weights at the automatic scale
  // (for the report only).
  const LossFunction report =
      options.loss == Loss::kSquared
          ? LossFunction{Loss::kCauchy, AutomaticScale(norms, ScaleFloor(out.measurement_space,
                                                                         data.reference_rms_m))}
          : loss;
  ReportOutliers(norms, report, options, &out);
  const bool use_moments = m.moments && options.loss == Loss::kSquared;
  const CostModel& model = use_moments ? static_cast<const CostModel&>(*m.moments)
                                       : static_cast<const CostModel&>(*m.samples);
  ReportUncertainty(cols, model, *solved, options, norms, loss, &out);
  out.cost_before = out.measurement_space ? cost_before : model.Cost(options.initial);
  out.message = ExtendedMessage(options, loss, out);
  out.time_s = std::chrono::duration<double>(FitClock::now() - start).count();
  return out;
}

}  // namespace radalign::core::internal
