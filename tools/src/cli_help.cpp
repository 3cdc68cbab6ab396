// What the command line itself tells a user: parse errors that name the unknown command or
// option with a suggestion and point at the subcommand's own --help, and the shell completions
// and man pages, all generated from the one CLI11 tree so that they cannot drift from it.

#include <algorithm>
#include <cctype>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include <fmt/core.h>

#include "cli.h"
#include "omnicap/core/text.h"

namespace omnicap::cli {
namespace {

namespace fs = std::filesystem;

std::vector<CLI::App*> subcommands_of(const CLI::App* app) {
  std::vector<CLI::App*> out;
  for (CLI::App* s : const_cast<CLI::App*>(app)->get_subcommands([](CLI::App*) { return true; })) {
    if (!s->get_group().empty()) out.push_back(s);  // an empty group hides it
  }
  return out;
}

/// "omnicap analyze coverage" for the subcommand `app`.
std::string path_of(const CLI::App* app) {
  std::vector<std::string> names;
  for (const CLI::App* a = app; a != nullptr; a = a->get_parent()) names.push_back(a->get_name());
  std::reverse(names.begin(), names.end());
  std::string out;
  for (const auto& n : names) out += (out.empty() ? "" : " ") + n;
  return out;
}

/// The long (else short) names of the options `app` and its parents accept, "--cameras".
std::vector<std::string> option_names(const CLI::App* app) {
  std::vector<std::string> out;
  for (const CLI::App* a = app; a != nullptr; a = a->get_parent()) {
    for (const CLI::Option* o : a->get_options()) {
      if (o->get_positional() && o->get_lnames().empty() && o->get_snames().empty()) continue;
      for (const auto& l : o->get_lnames()) out.push_back("--" + l);
      for (const auto& s : o->get_snames()) out.push_back("-" + s);
    }
  }
  return out;
}

const CLI::Option* find_option(const CLI::App* app, const std::string& name) {
  for (const CLI::App* a = app; a != nullptr; a = a->get_parent()) {
    if (const CLI::Option* o = a->get_option_no_throw(name)) return o;
  }
  return nullptr;
}

/// "; did you mean 'rig'?" for the nearest candidate (a typo's few edits, or a prefix), or "".
std::string suggestion(const std::string& given, const std::vector<std::string>& candidates) {
  std::string best;
  std::size_t best_distance = std::max<std::size_t>(2, given.size() / 3) + 1;
  for (const auto& c : candidates) {
    std::size_t d = edit_distance(given, c);
    if (given.size() >= 3 && c.rfind(given, 0) == 0) d = 1;
    if (d < best_distance) {
      best = c;
      best_distance = d;
    }
  }
  return best.empty() ? "" : "; did you mean '" + best + "'?";
}

bool is_number(const std::string& text, bool integer) {
  if (text.empty()) return false;
  char* end = nullptr;
  if (integer) {
    (void)std::strtoll(text.c_str(), &end, 10);
  } else {
    (void)std::strtod(text.c_str(), &end);
  }
  return end != nullptr && *end == '\0';
}

/// The problem CLI11's message words less well, found by walking the command line through the
/// tree: an unknown command or option, or a number that is not one. Empty if none is found.
struct Finding {
  const CLI::App* where = nullptr;
  std::string message;
};
Finding walk(const CLI::App& root, const std::vector<std::string>& args) {
  const CLI::App* cur = &root;
  for (std::size_t i = 0; i < args.size(); ++i) {
    const std::string& arg = args[i];
    if (arg == "--") break;
    if (arg.size() > 1 && arg[0] == '-' && !is_number(arg, false)) {
      const std::size_t eq = arg.find('=');
      const std::string name = arg.substr(0, eq);
      const CLI::Option* o = find_option(cur, name);
      if (o == nullptr) {
        return {cur, fmt::format("{}: unknown option {}{}", path_of(cur), name,
                                 suggestion(name, option_names(cur)))};
      }
      if (o->get_items_expected_max() == 0) continue;  // a flag
      std::string value;
      if (eq != std::string::npos) {
        value = arg.substr(eq + 1);
      } else if (i + 1 < args.size()) {
        value = args[++i];
      } else {
        continue;  // CLI11 says the value is missing
      }
      // CLI11 appends its checks' descriptions: "INT:INT in [2 - 100000]".
      const std::string full_type = o->get_type_name();
      const std::string type = full_type.substr(0, full_type.find(':'));
      const bool integer = type == "INT" || type == "UINT";
      if ((integer || type == "FLOAT" || type == "NUMBER") && !is_number(value, integer)) {
        return {cur, fmt::format("{} {}: '{}' is not a number{}", path_of(cur), name, value,
                                 integer ? " (a whole number is expected)" : "")};
      }
      continue;
    }
    // Hidden ones too: they are still commands.
    const std::vector<CLI::App*> subs =
        const_cast<CLI::App*>(cur)->get_subcommands([](CLI::App*) { return true; });
    if (subs.empty()) continue;  // a positional argument of a leaf command
    const auto named =
        std::find_if(subs.begin(), subs.end(), [&](CLI::App* s) { return s->check_name(arg); });
    if (named != subs.end()) {
      cur = *named;
      continue;
    }
    // get_options() returns a new vector at each call: one copy, as begin and end of two copies
    // walk off the first (AddressSanitizer caught it).
    const std::vector<const CLI::Option*> options = cur->get_options();
    const bool has_positionals = std::any_of(
        options.begin(), options.end(), [](const CLI::Option* o) { return o->get_positional(); });
    if (has_positionals) continue;
    std::vector<std::string> names;
    for (const CLI::App* s : subcommands_of(cur)) names.push_back(s->get_name());
    return {cur,
            fmt::format("{}: unknown command '{}'{}", path_of(cur), arg, suggestion(arg, names))};
  }
  return {cur, ""};
}

/// The deepest subcommand CLI11 had reached when it stopped.
const CLI::App* reached(const CLI::App& root) {
  const CLI::App* cur = &root;
  while (true) {
    const auto subs = cur->get_subcommands();
    if (subs.empty()) return cur;
    cur = subs.front();
  }
}

// --- completions ---------------------------------------------------------------------------

struct Node {
  std::string path;                                       // "omnicap analyze coverage"
  std::vector<std::pair<std::string, std::string>> subs;  // name, description
  std::vector<std::string> options;
};

void collect(const CLI::App* app, std::vector<Node>& out) {
  Node n{path_of(app), {}, {}};
  for (const CLI::App* s : subcommands_of(app))
    n.subs.emplace_back(s->get_name(), s->get_description());
  for (const CLI::Option* o : app->get_options()) {
    if (o->get_group().empty()) continue;
    for (const auto& l : o->get_lnames()) n.options.push_back("--" + l);
    for (const auto& s : o->get_snames()) n.options.push_back("-" + s);
  }
  out.push_back(n);
  for (const CLI::App* s : subcommands_of(app)) collect(s, out);
}

std::string join(const std::vector<std::string>& v) {
  std::string out;
  for (const auto& s : v) out += (out.empty() ? "" : " ") + s;
  return out;
}

/// The first sentence of a description, on one line, without quotes that would end a string.
std::string summary(std::string d, char quote) {
  const std::size_t stop = d.find(". ");
  if (stop != std::string::npos) d = d.substr(0, stop);
  for (char& c : d) {
    if (c == '\n') c = ' ';
    if (c == quote || c == '`' || c == '$' || c == '\\') c = ' ';
  }
  return d;
}

std::string bash_completion(const CLI::App& root) {
  std::vector<Node> nodes;
  collect(&root, nodes);
  std::string out =
      "# bash completion for omnicap, generated by `omnicap completion bash` from its command\n"
      "# tree: the subcommands and options of the command being typed; files otherwise.\n"
      "_omnicap() {\n"
      "  local cur=${COMP_WORDS[COMP_CWORD]} cmd=omnicap i subs opts\n"
      "  for ((i = 1; i < COMP_CWORD; i++)); do\n"
      "    case \"$cmd ${COMP_WORDS[i]}\" in\n";
  for (std::size_t k = 1; k < nodes.size(); ++k) {
    out += "      \"" + nodes[k].path + "\") cmd=\"" + nodes[k].path + "\" ;;\n";
  }
  out += "    esac\n  done\n  case $cmd in\n";
  for (const auto& n : nodes) {
    std::vector<std::string> names;
    for (const auto& s : n.subs) names.push_back(s.first);
    out += "    \"" + n.path + "\") subs=\"" + join(names) + "\" opts=\"" + join(n.options) +
           "\" ;;\n";
  }
  out +=
      "  esac\n"
      "  if [[ $cur == -* ]]; then\n"
      "    COMPREPLY=($(compgen -W \"$opts\" -- \"$cur\"))\n"
      "  elif [[ -n $subs ]]; then\n"
      "    COMPREPLY=($(compgen -W \"$subs\" -- \"$cur\"))\n"
      "  else\n"
      "    COMPREPLY=()  # -o default: file names\n"
      "  fi\n"
      "}\n"
      "complete -o default -F _omnicap omnicap\n";
  return out;
}

std::string zsh_completion(const CLI::App& root) {
  std::vector<Node> nodes;
  collect(&root, nodes);
  std::string out =
      "#compdef omnicap\n"
      "# zsh completion for omnicap, generated by `omnicap completion zsh` from its command tree:\n"
      "# the subcommands (with their descriptions) and options of the command being typed.\n"
      "_omnicap() {\n"
      "  local cmd=omnicap i\n"
      "  local -a subs opts\n"
      "  for ((i = 2; i < CURRENT; i++)); do\n"
      "    case \"$cmd ${words[i]}\" in\n";
  for (std::size_t k = 1; k < nodes.size(); ++k) {
    out += "      (\"" + nodes[k].path + "\") cmd=\"" + nodes[k].path + "\" ;;\n";
  }
  out += "    esac\n  done\n  case $cmd in\n";
  for (const auto& n : nodes) {
    out += "    (\"" + n.path + "\")\n      subs=(";
    for (const auto& [name, description] : n.subs) {
      out += " '" + name + ":" + summary(description, '\'') + "'";
    }
    out += " )\n      opts=(" + join(n.options) + ") ;;\n";
  }
  out +=
      "  esac\n"
      "  if [[ ${words[CURRENT]} == -* ]]; then\n"
      "    compadd -- $opts\n"
      "  elif (( ${#subs} )); then\n"
      "    _describe -t commands command subs\n"
      "  else\n"
      "    _files\n"
      "  fi\n"
      "}\n"
      "_omnicap \"$@\"\n";
  return out;
}

// --- man pages -----------------------------------------------------------------------------

/// Text for roff: backslashes and hyphens escaped, no line starting with a control character.
std::string roff(const std::string& text) {
  std::string out;
  bool line_start = true;
  for (char c : text) {
    if (line_start && (c == '.' || c == '\'')) out += "\\&";
    if (c == '\\') {
      out += "\\e";
    } else if (c == '-') {
      out += "\\-";
    } else {
      out += c;
    }
    line_start = c == '\n';
  }
  return out;
}

std::string page_name(const CLI::App* app) {
  std::string p = path_of(app);
  std::replace(p.begin(), p.end(), ' ', '-');
  return p;
}

std::string man_page(const CLI::App* app, const std::string& version) {
  const std::string name = page_name(app);
  std::string upper = name;
  for (char& c : upper) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  std::string out = ".TH " + upper + " 1 \"\" \"omnicap " + version + "\" \"omnicap manual\"\n";
  out += ".SH NAME\n" + roff(name) + " \\- " + roff(summary(app->get_description(), '"')) + "\n";
  out += ".SH SYNOPSIS\n.B " + roff(path_of(app)) + "\n";
  std::vector<const CLI::Option*> positionals, options;
  for (const CLI::Option* o : app->get_options()) {
    if (o->get_group().empty()) continue;
    (o->get_positional() && o->get_lnames().empty() ? positionals : options).push_back(o);
  }
  if (!options.empty()) out += "[\\fIOPTIONS\\fR]\n";
  for (const CLI::Option* p : positionals) {
    out += (p->get_required() ? "\\fI" : "[\\fI") + roff(p->get_name()) +
           (p->get_required() ? "\\fR\n" : "\\fR]\n");
  }
  const auto subs = subcommands_of(app);
  if (!subs.empty()) out += "\\fICOMMAND\\fR ...\n";
  out += ".SH DESCRIPTION\n" + roff(app->get_description()) + "\n";
  if (!positionals.empty() || !options.empty()) {
    out += ".SH OPTIONS\n";
    for (const auto* group : {&positionals, &options}) {
      for (const CLI::Option* o : *group) {
        std::string names;
        for (const auto& s : o->get_snames()) names += (names.empty() ? "" : ", ") + ("-" + s);
        for (const auto& l : o->get_lnames()) names += (names.empty() ? "" : ", ") + ("--" + l);
        if (names.empty()) names = o->get_name();
        out += ".TP\n.B " + roff(names);
        if (o->get_items_expected_max() > 0 && !o->get_type_name().empty()) {
          out += " \\fI" + roff(o->get_type_name()) + "\\fR";
        }
        out += "\n" + roff(o->get_description());
        if (!o->get_default_str().empty()) out += " (default: " + roff(o->get_default_str()) + ")";
        if (o->get_required()) out += " (required)";
        out += "\n";
      }
    }
  }
  if (!subs.empty()) {
    out += ".SH COMMANDS\n";
    for (const CLI::App* s : subs) {
      out += ".TP\n.B " + roff(s->get_name()) + "\n" + roff(s->get_description()) + " See \\fB" +
             roff(page_name(s)) + "\\fR(1).\n";
    }
  }
  out += ".SH SEE ALSO\n";
  if (app->get_parent() != nullptr) {
    out += "\\fB" + roff(page_name(app->get_parent())) + "\\fR(1), ";
  }
  out += "\\fBomnicapd\\fR: docs/daemon.md; the formats: shared/spec/interfaces.md\n";
  return out;
}

void write_man_pages(const CLI::App* app, const fs::path& dir, const std::string& version,
                     int& count) {
  const fs::path file = dir / (page_name(app) + ".1");
  std::ofstream out(file);
  out << man_page(app, version);
  if (!out) throw CommandFailed(file.string() + ": cannot write");
  ++count;
  for (const CLI::App* s : subcommands_of(app)) write_man_pages(s, dir, version, count);
}

const CLI::App& root_of(const CLI::App* app) {
  while (app->get_parent() != nullptr) app = app->get_parent();
  return *app;
}

}  // namespace

int report_parse_error(const CLI::App& app, int argc, char** argv, const CLI::ParseError& e) {
  const Finding f = walk(app, std::vector<std::string>(argv + 1, argv + argc));
  const CLI::App* where = f.message.empty() ? reached(app) : f.where;
  const std::string path = path_of(where);
  if (!f.message.empty()) {
    std::cerr << f.message << "\n";
  } else {
    // "omnicap take export: --out is required", CLI11's words after the command's name.
    std::cerr << path << ": " << e.what() << "\n";
  }
  std::cerr << "Run `" << path << " --help` for usage.\n";
  return kExitBadInput;
}

void add_help_commands(CLI::App& app, const std::string& version) {
  auto shell = std::make_shared<std::string>();
  CLI::App* completion = app.add_subcommand(
      "completion",
      "Print the shell completion script for bash or zsh, generated from the commands. bash: "
      "`source <(omnicap completion bash)`, or save it as "
      "/usr/share/bash-completion/completions/omnicap; zsh: save it as _omnicap in a folder of "
      "$fpath (the install puts both there)");
  completion->add_option("SHELL", *shell, "bash or zsh")
      ->required()
      ->check(CLI::IsMember({"bash", "zsh"}));
  completion->callback([shell, completion] {
    const CLI::App& root = root_of(completion);
    std::cout << (*shell == "bash" ? bash_completion(root) : zsh_completion(root));
  });
  auto dir = std::make_shared<std::string>();
  CLI::App* man = app.add_subcommand(
      "man",
      "Write the man pages, generated from the commands: omnicap.1 and one per subcommand "
      "(omnicap-take-export.1, ...), into DIR (the build does, into build/man; the install puts "
      "them in man1)");
  man->add_option("--out", *dir, "Output directory")->required();
  man->callback([dir, man, version] {
    std::error_code ec;
    fs::create_directories(*dir, ec);
    if (ec) throw BadInput(fmt::format("--out {}: {}", *dir, ec.message()));
    int count = 0;
    write_man_pages(&root_of(man), *dir, version, count);
    std::cout << fmt::format("wrote {} man pages into {}\n", count, *dir);
  });
}

}  // namespace omnicap::cli
