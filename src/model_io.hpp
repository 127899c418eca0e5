// A pinocchio::Model from its text serialisation (pin.Model.saveToString()).
//
// The only translation unit that includes <pinocchio/serialization.hpp> is model_io.cpp:
// that header (Boost.Serialization, Boost.Asio, the archives of every joint, geometry and
// constraint type) and the instantiation of loadFromString cost about 30 s of compile CPU
// and 1 GB of compiler memory in each file that includes it (docs/benchmarks.md, "Build").
#pragma once

#include <string>

#include <pinocchio/multibody/fwd.hpp>

namespace pd {

// model.loadFromString(serialized): the same call, compiled once.
void load_model(const std::string& serialized, pinocchio::Model& model);

}  // namespace pd
