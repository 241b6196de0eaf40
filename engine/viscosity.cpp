#include "engine/viscosity.h"

namespace decant::engine {

int apply_viscosity(const FluidModel& /*model*/, FluidState& /*state*/, double /*dt*/) {
  return 0;  // identity: the slot for issue 4 (see viscosity.h for the inputs it has)
}

}  // namespace decant::engine
