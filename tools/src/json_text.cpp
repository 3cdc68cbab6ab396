// JSON output that cannot fail (json_text.h).

#include "json_text.h"

#include "omnicap/core/text.h"

namespace omnicap::cli {

namespace {

using json = nlohmann::ordered_json;

json printable(const json& j) {
  if (j.is_string()) return printable_utf8(j.get_ref<const std::string&>());
  if (j.is_array()) {
    json out = json::array();
    for (const auto& v : j) out.push_back(printable(v));
    return out;
  }
  if (j.is_object()) {
    json out = json::object();
    for (const auto& [k, v] : j.items()) out[printable_utf8(k)] = printable(v);
    return out;
  }
  return j;
}

}  // namespace

std::string json_text(const json& j, int indent) {
  return printable(j).dump(indent);
}

}  // namespace omnicap::cli
