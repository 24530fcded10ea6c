#pragma once
// The umbrella header: everything a program using bvhkit needs.
#include "bvhkit/build.hpp"
#include "bvhkit/bvh.hpp"
#include "bvhkit/context.hpp"
#include "bvhkit/cost.hpp"
#include "bvhkit/error.hpp"
#include "bvhkit/io.hpp"
#include "bvhkit/mesh_buffer.hpp"
#include "bvhkit/rays.hpp"
#include "bvhkit/scene.hpp"
#include "bvhkit/trace.hpp"
#include "bvhkit/types.h"
#include "bvhkit/validate.hpp"
