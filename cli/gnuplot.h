// Figures drawn by gnuplot: the script is written beside the PNG, so a figure
// can be redrawn (or restyled) from its data without the run that made it.
#pragma once

#include <string>

#include "absl/status/status.h"

namespace desac::cli {

// Writes `out`.gp (a pngcairo terminal of this size, then `body`) and runs
// gnuplot on it; Unavailable without gnuplot, Internal if it fails.
absl::Status Draw(const std::string& out, const std::string& body, int width = 1200, int height = 900);

}  // namespace desac::cli
