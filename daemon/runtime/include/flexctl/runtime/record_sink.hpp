#pragma once

/// @file
/// Where cycle records go: the one interface the telemetry writer (CSV through the SPSC ring)
/// and the app's metrics accumulator both implement, so a run's records are consumed as they
/// are produced instead of being written out and read back.

#include "flexctl/runtime/record.hpp"

namespace flexctl::runtime {

/// Takes cycle records, in sample order, from one thread at a time.
///
/// Whether `push` is real-time safe is the implementation's to say: a sink given to the cycle
/// runs on the loop thread and must be (TelemetryWriter is: it copies into its ring and counts a
/// drop when the ring is full); a sink downstream of the telemetry writer runs on the writer's
/// thread and may allocate.
class RecordSink {
 public:
  virtual ~RecordSink() = default;
  /// One record. Never throws: a sink that cannot keep a record counts or flags it itself.
  virtual void push(const CycleRecord& rec) noexcept = 0;
};

}  // namespace flexctl::runtime
