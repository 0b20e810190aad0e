// What both adapters share: the worker pool, the admission budget, the calls in flight, the
// metrics, the request log and the compute options. Owned by the Server, which outlives both
// adapters.
#pragma once

#include <atomic>

#include "service/admission.h"
#include "service/auth.h"
#include "service/call.h"
#include "service/metrics.h"
#include "service/request_log.h"
#include "service/worker_pool.h"

namespace radalign::service {

struct ServiceContext {
  WorkerPool& pool;
  Admission& admission;
  InFlight& in_flight;
  Metrics& metrics;
  const RequestLog& log;
  const ComputeOptions& compute;
  const std::atomic<bool>& ready;        // false before start-up ends and once draining begins
  const BearerTokens* tokens = nullptr;  // Fit and Simulate need one of these; null: open
};

}  // namespace radalign::service
