/* tagpose.h — libtagpose, the umbrella header. No GStreamer in here. */
#pragma once

#include "tp-error.h"
#include "tp-pose.h"
#include "tp-camera.h"
#include "tp-detect.h"
#include "tp-refine.h"
#include "tp-lut.h"
#include "tp-pnp.h"
#include "tp-fusion.h"
#include "tp-render.h"
#include "tp-posecsv.h"
#include "tp-trajectory.h"
#include "tp-design.h"
#include "tp-arraydoc.h"
#include "tp-calib.h"
#include "tp-steps.h"
#include "tp-plot.h"
