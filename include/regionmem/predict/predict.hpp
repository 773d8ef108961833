// SPDX-License-Identifier: BSD-3-Clause
// regionmem: everything of region prediction (concepts, default adaptive model, MLP, baselines,
// EMA, metrics).
// JSON save/load lives apart in regionmem/io/predict_json.hpp.
#pragma once

#include "regionmem/predict/adaptive.hpp"
#include "regionmem/predict/baselines.hpp"
#include "regionmem/predict/binary.hpp"
#include "regionmem/predict/ema.hpp"
#include "regionmem/predict/metrics.hpp"
#include "regionmem/predict/mlp.hpp"
#include "regionmem/predict/region_predictor.hpp"
