#include <cstdio>
#include <stdexcept>

#include "flexctl/app/commands.hpp"
#if FLEXCTL_HAVE_COMEDI
#include "flexctl/hal/comedi_daq.hpp"
#endif

namespace flexctl::app {

int cmd_daq_info(const config::Config& cfg) {
#if FLEXCTL_HAVE_COMEDI
  const hal::ComediDaq daq(cfg.daq, cfg.amplifiers);
  std::printf("%s", daq.describe().c_str());
  return kExitOk;
#else
  (void)cfg;
  throw std::invalid_argument(
      "daq-info needs the Comedi backend (built without FLEXCTL_WITH_COMEDI)");
#endif
}

}  // namespace flexctl::app
