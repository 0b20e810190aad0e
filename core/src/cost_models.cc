#include "cost_models.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <string>

namespace radalign::core {

using internal::Columns;
using internal::ModelPoint;
using internal::SampleJacobian;

using internal::SampleJacobian;

Biconic MeasureWithBias(const Orientation& nominal, const FullBias& bias,
                        const Vec3& position_site_m) {
  const ModelPoint m = internal::MakeModelPoint(nominal, bias);
  const Vec3 x = m.a * (position_site_m - m.site_m);
  const double range = x.norm();
  return {m.gain * range + m.range_bias_m, x[1] / range, x[2] / range};
}

namespace {
const Columns& AllColumns() {
  static const Columns all([] {
    std::vector<Parameter> v;
    for (int p = 0; p < kParameterCount; ++p) v.push_back(static_cast<Parameter>(p));
    return v;
  }());
  return all;
}
}  // namespace

SampleLinearisation LinearisePosition(const Orientation& nominal, const FullBias& theta,
                                      const Biconic& measured, const Vec3& reference_site_m,
                                      const Vec3& velocity_mps, const Vec3& acceleration_mps2) {
  SampleJacobian j;
  SampleLinearisation out;
  out.residual = internal::PositionResidual(
      internal::MakeModelPoint(nominal, theta), AllColumns(),
      DirectionCosines(measured.sin_phi_b, measured.sin_phi_h), measured.range_m, reference_site_m,
      velocity_mps, acceleration_mps2, &j);
  out.jacobian = j;
  return out;
}

SampleLinearisation LineariseMeasurement(const Orientation& nominal, const FullBias& theta,
                                         const MeasurementNoise& noise, const Biconic& measured,
                                         const Vec3& reference_site_m, const Vec3& velocity_mps,
                                         const Vec3& acceleration_mps2) {
  SampleJacobian j;
  SampleLinearisation out;
  const Vec3 inverse_sigma(1.0 / noise.sigma_range_m, 1.0 / noise.sigma_sin_phi_b,
                           1.0 / noise.sigma_sin_phi_h);
  out.residual = internal::MeasurementResidual(
      internal::MakeModelPoint(nominal, theta), AllColumns(), inverse_sigma, measured,
      reference_site_m, velocity_mps, acceleration_mps2, &j);
  out.jacobian = j;
  return out;
}

namespace internal {

const std::vector<Parameter>& PaperParameters() {
  static const std::vector<Parameter> paper = {Parameter::kEpsilon, Parameter::kTau,
                                               Parameter::kBetaA};
  return paper;
}

Status CheckSample(const Biconic& b, const Vec3& reference_m, std::size_t i, std::size_t k) {
  const auto bad = [&](SampleField field, SampleFault fault, std::string message) {
    return Status::InvalidSample({.track = i, .sample = k, .field = field, .fault = fault},
                                 std::move(message));
  };
  const std::pair<SampleField, double> radar[] = {{SampleField::kRange, b.range_m},
                                                  {SampleField::kSinPhiB, b.sin_phi_b},
                                                  {SampleField::kSinPhiH, b.sin_phi_h}};
  if (!IsValidBiconic(b)) {
    for (const auto& [field, value] : radar) {
      if (!std::isfinite(value)) return bad(field, SampleFault::kNonFinite, "non-finite value");
    }
    if (b.range_m <= 0.0)
      return bad(SampleField::kRange, SampleFault::kNotPositive, "range_m must be > 0");
    return bad(SampleField::kSinPhiH, SampleFault::kOutsideDomain, "sin_phi_b^2 + sin_phi_h^2 > 1");
  }
  const std::pair<SampleField, double> reference[] = {{SampleField::kRefNorth, reference_m[0]},
                                                      {SampleField::kRefUp, reference_m[1]},
                                                      {SampleField::kRefEast, reference_m[2]}};
  for (const auto& [field, value] : reference) {
    if (!std::isfinite(value)) {
      return bad(field, SampleFault::kNonFinite, "non-finite reference position");
    }
  }
  return Status::Ok();
}

namespace {

Status CheckLengths(const FitTrack& t, std::size_t i) {
  const SampleLocation track{.track = i,
                             .sample = std::nullopt,
                             .field = SampleField::kLengths,
                             .fault = SampleFault::kLengthMismatch};
  if (t.reference_m.size() != t.radar.size()) {
    return Status::InvalidSample(track, std::to_string(t.radar.size()) + " radar samples but " +
                                            std::to_string(t.reference_m.size()) +
                                            " reference positions");
  }
  if (!t.time_s.empty() && t.time_s.size() != t.radar.size()) {
    return Status::InvalidSample(track, std::to_string(t.time_s.size()) + " times but " +
                                            std::to_string(t.radar.size()) + " samples");
  }
  return Status::Ok();
}

// The stamps the time bias needs: >= 3, finite, strictly increasing.
Status CheckStamps(const FitTrack& t, std::size_t i) {
  if (t.time_s.size() < 3) {
    return Status::InvalidSample({.track = i,
                                  .sample = std::nullopt,
                                  .field = SampleField::kTime,
                                  .fault = SampleFault::kTooFewStamps},
                                 "the time bias needs >= 3 stamped samples per track (" +
                                     std::to_string(t.time_s.size()) + " given)");
  }
  for (std::size_t k = 0; k < t.time_s.size(); ++k) {
    if (!std::isfinite(t.time_s[k])) {
      return Status::InvalidSample(
          {.track = i, .sample = k, .field = SampleField::kTime, .fault = SampleFault::kNonFinite},
          "non-finite");
    }
    if (k > 0 && !(t.time_s[k] > t.time_s[k - 1])) {
      return Status::InvalidSample({.track = i,
                                    .sample = k,
                                    .field = SampleField::kTime,
                                    .fault = SampleFault::kNotIncreasing},
                                   "not after the previous stamp");
    }
  }
  return Status::Ok();
}

}  // namespace

StatusOr<Data> Prepare(std::span<const FitTrack> tracks, bool timed) {
  Data d;
  d.tracks = tracks;
  d.timed = timed;
  d.direction.resize(tracks.size());
  if (timed) {
    d.velocity.resize(tracks.size());
    d.acceleration.resize(tracks.size());
  }
  double sum_b2 = 0.0;
  for (std::size_t i = 0; i < tracks.size(); ++i) {
    const FitTrack& t = tracks[i];
    if (Status s = CheckLengths(t, i); !s.ok()) return s;
    d.direction[i].reserve(t.radar.size());
    for (std::size_t k = 0; k < t.radar.size(); ++k) {
      if (Status s = CheckSample(t.radar[k], t.reference_m[k], i, k); !s.ok()) return s;
      const Biconic& b = t.radar[k];
      d.direction[i].push_back(DirectionCosines(b.sin_phi_b, b.sin_phi_h));
      sum_b2 += t.reference_m[k].squaredNorm();
    }
    d.samples += static_cast<std::int64_t>(t.radar.size());
    if (!timed || t.radar.empty()) continue;
    if (Status s = CheckStamps(t, i); !s.ok()) return s;
    internal::ReferenceDerivatives(t.time_s, t.reference_m, &d.velocity[i], &d.acceleration[i]);
  }
  if (d.samples == 0) return Status::InvalidArgument("no samples");
  d.reference_rms_m = std::sqrt(sum_b2 / static_cast<double>(d.samples));
  return d;
}

Moments ReduceMoments(const Data& data, const Mat3& w0, std::size_t i) {
  constexpr int kChunk = 64;
  Eigen::Matrix<double, 16, kChunk> x;
  Moments z = Moments::Zero();
  int filled = 0;
  auto flush = [&]() {
    if (filled == 0) return;
    z.selfadjointView<Eigen::Lower>().rankUpdate(x.leftCols(filled));
    filled = 0;
  };
  {
    const FitTrack& t = data.tracks[i];
    for (std::size_t k = 0; k < data.direction[i].size(); ++k) {
      PollStop(data.stop, k);
      const Vec3& p = data.direction[i][k];
      const Vec3 a = t.radar[k].range_m * p;
      auto col = x.col(filled);
      col.segment<3>(kE) = w0 * a - t.reference_m[k];
      col.segment<3>(kA) = a;
      col.segment<3>(kP) = p;
      col.segment<3>(kV) = data.Velocity(i, k);
      col.segment<3>(kAcc) = data.Acceleration(i, k);
      col[kOne] = 1.0;
      if (++filled == kChunk) flush();
    }
  }
  flush();
  z.triangularView<Eigen::StrictlyUpper>() = z.transpose();
  return z;
}

double ReducedModel::Linearize(const FullBias& theta, ParameterVector* g,
                               ParameterMatrix* h) const {
  const AngleBias angles = theta.head<3>();
  const Orientation o = WithBias(nominal_, angles);
  const std::array<Mat3, 3> da = SiteToAntennaDerivatives(o);
  const Mat3 e = about_w0_.cross_error + (SiteToAntenna(o).transpose() - w0_) * about_w0_.scatter;
  *g = ParameterVector(3);
  for (int i = 0; i < 3; ++i) (*g)[i] = da[i].cwiseProduct(e.transpose()).sum();  // tr(dA_i E)
  *h = NormalMatrix(nominal_, angles, about_w0_.scatter);
  return objective_(angles);
}

std::vector<double> ResidualNorms(const SampleModel& model, const Orientation& nominal,
                                  const Data& data, const FullBias& theta) {
  const ModelPoint m = internal::MakeModelPoint(nominal, theta);
  std::vector<double> out;
  out.reserve(static_cast<std::size_t>(data.samples));
  for (std::size_t i = 0; i < data.direction.size(); ++i) {
    for (std::size_t k = 0; k < data.direction[i].size(); ++k) {
      PollStop(data.stop, k);
      out.push_back(model.Residual(m, i, k, nullptr).norm());
    }
  }
  return out;
}

}  // namespace internal
}  // namespace radalign::core
