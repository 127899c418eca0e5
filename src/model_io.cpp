// See model_io.hpp: the one translation unit with Pinocchio's Boost serialization.
#include "model_io.hpp"

#include <pinocchio/multibody/model.hpp>
#include <pinocchio/serialization.hpp>

namespace pd {

void load_model(const std::string& serialized, pinocchio::Model& model) {
  model.loadFromString(serialized);
}

}  // namespace pd
