// The methods' registration table (methods.cpp): one row per method.
#pragma once
#include "bvhkit/build.hpp"
#include "raw_tree.hpp"

namespace bvhkit::detail {

struct MethodRow {
  Method method;
  const char* name;
  const char* summary;
  std::string (*settings)(const BuildOptions&);
  void (*check)(const BuildOptions&);  ///< the method's own options (every row's runs on every build); may be null
  RawTree (*raw_tree)(Context&, Primitives&, const BuildOptions&, PhaseTimer&, BuildStats*);  ///< null for auto
  std::vector<MethodOption> options;  ///< the tools' options for the method
};

const std::vector<MethodRow>& method_table();
const MethodRow& method_row(Method m);

}  // namespace bvhkit::detail
