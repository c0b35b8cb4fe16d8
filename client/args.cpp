#include "client/args.h"

#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstdlib>

#include "client/cli_util.h"

namespace pdemesh::cli {

ArgParser::ArgParser(std::string synopsis) : synopsis_(std::move(synopsis)) {
  Option help;
  help.name = "--help";
  help.alias = "-h";
  help.help = "this help";
  options_.push_back(std::move(help));
}

void ArgParser::flag(const std::string& name, bool* out, const std::string& help) {
  Option o;
  o.name = name;
  o.help = help;
  o.set = [out](const std::string&, std::string&, std::string&) {
    *out = true;
    return true;
  };
  options_.push_back(std::move(o));
}

void ArgParser::value(const std::string& name, const std::string& metavar, std::string* out,
                      const std::string& help, const std::string& alias) {
  Option o;
  o.name = name;
  o.alias = alias;
  o.metavar = metavar;
  o.help = help;
  o.takes_value = true;
  o.set = [out](const std::string& v, std::string&, std::string&) {
    *out = v;
    return true;
  };
  options_.push_back(std::move(o));
}

void ArgParser::integer(const std::string& name, const std::string& metavar, int* out, int minimum,
                        int maximum, const std::string& help) {
  Option o;
  o.name = name;
  o.metavar = metavar;
  o.help = help;
  o.takes_value = true;
  o.set = [=](const std::string& v, std::string& error, std::string&) {
    int parsed = 0;
    const auto r = std::from_chars(v.data(), v.data() + v.size(), parsed);
    if (v.empty() || r.ec != std::errc() || r.ptr != v.data() + v.size() || parsed < minimum ||
        parsed > maximum) {
      error = name + " needs an integer from " + std::to_string(minimum) + " to " + std::to_string(maximum);
      return false;
    }
    *out = parsed;
    return true;
  };
  options_.push_back(std::move(o));
}

void ArgParser::positive_number(const std::string& name, const std::string& metavar, double* out,
                                const std::string& help) {
  Option o;
  o.name = name;
  o.metavar = metavar;
  o.help = help;
  o.takes_value = true;
  o.set = [=](const std::string& v, std::string& error, std::string&) {
    char* end = nullptr;
    const double parsed = std::strtod(v.c_str(), &end);
    if (v.empty() || !end || *end || !(parsed > 0) || !std::isfinite(parsed)) {
      error = name + " needs a positive number";
      return false;
    }
    *out = parsed;
    return true;
  };
  options_.push_back(std::move(o));
}

void ArgParser::job_options(wire::JobOptions* out) {
  for (const wire::OptionSpec& spec : wire::job_option_table()) {
    Option o;
    o.name = spec.flag;
    o.metavar = spec.type == wire::OptionType::choice ? spec.range_text()
                                                      : std::string(spec.unit[0] ? spec.unit : "N");
    for (char& c : o.metavar) {
      if (spec.type != wire::OptionType::choice)
        c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
    }
    o.help = std::string(spec.doc) + " Default " + spec.default_value() +
             (spec.type != wire::OptionType::choice ? ", " + spec.range_text() : std::string()) + ".";
    o.takes_value = true;
    const std::string name = spec.name;
    const std::string flag = spec.flag;
    o.set = [out, name, flag](const std::string& v, std::string& error, std::string& code) {
      Status s = out->set(name, v);
      if (!s) {
        // The table's message names the option by its API name; the CLI user typed the flag.
        error = flag + ": " + s.error().message;
        code = s.error().code;
        return false;
      }
      return true;
    };
    options_.push_back(std::move(o));
  }
}

void ArgParser::positionals(std::vector<std::string>* out, std::size_t min, std::size_t max,
                            const std::string& names) {
  positionals_ = out;
  min_positionals_ = min;
  max_positionals_ = max;
  positional_names_ = names;
}

const ArgParser::Option* ArgParser::find(const std::string& arg) const {
  for (const Option& o : options_) {
    if (arg == o.name || (!o.alias.empty() && arg == o.alias)) return &o;
  }
  return nullptr;
}

void ArgParser::print_help() const {
  std::printf("usage: %s\n", synopsis_.c_str());
  if (options_.size() > 1) std::printf("\noptions:\n");
  for (const Option& o : options_) {
    std::string left = "  " + (o.alias.empty() ? "" : o.alias + ", ") + o.name;
    if (o.takes_value) left += " " + o.metavar;
    if (left.size() < 28)
      left.resize(28, ' ');
    else
      left += "\n" + std::string(28, ' ');
    std::printf("%s %s\n", left.c_str(), o.help.c_str());
  }
  if (!epilog_.empty()) std::printf("\n%s\n", epilog_.c_str());
}

void ArgParser::print_usage_error(const std::string& message, const std::string& code) const {
  std::fprintf(stderr, "pdemesh: error [%s]: %s\nusage: %s\n", code.c_str(), message.c_str(),
               synopsis_.c_str());
}

ArgParser::Outcome ArgParser::parse(int argc, char** argv) {
  std::vector<std::string> positional;
  bool only_positionals = false;
  auto fail = [&](const std::string& message, const std::string& code = "usage") {
    print_usage_error(message, code);
    return outcome_ = Outcome::usage_error;
  };
  for (int i = 1; i < argc; ++i) {
    std::string arg = argv[i];
    if (only_positionals || arg.empty() || arg[0] != '-' || arg == "-") {
      positional.push_back(arg);
      continue;
    }
    if (arg == "--") {
      only_positionals = true;
      continue;
    }
    // --name=value as well as --name value.
    std::string inline_value;
    bool has_inline = false;
    if (const auto eq = arg.find('='); arg.rfind("--", 0) == 0 && eq != std::string::npos) {
      inline_value = arg.substr(eq + 1);
      arg = arg.substr(0, eq);
      has_inline = true;
    }
    const Option* o = find(arg);
    if (!o) return fail("unknown option " + arg + " (see --help)");
    if (o->name == "--help") {
      print_help();
      return outcome_ = Outcome::help;
    }
    std::string v;
    if (o->takes_value) {
      if (has_inline)
        v = inline_value;
      else if (i + 1 < argc)
        v = argv[++i];
      else
        return fail(arg + " needs a value (" + o->metavar + ")");
    } else if (has_inline) {
      return fail(arg + " takes no value");
    }
    std::string error, code = "usage";
    if (!o->set(v, error, code)) return fail(error, code);
  }
  if (positional.size() < min_positionals_) return fail("missing " + positional_names_);
  if (positional.size() > max_positionals_) {
    return fail(positionals_ ? "too many arguments (expected " + positional_names_ + ")"
                             : "unexpected argument " + positional.front());
  }
  if (positionals_) *positionals_ = std::move(positional);
  return outcome_ = Outcome::run;
}

int ArgParser::exit_code() const { return outcome_ == Outcome::help ? kExitOk : kExitUsage; }

}  // namespace pdemesh::cli
