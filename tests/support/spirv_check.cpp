#include "spirv_check.h"

#include <spirv-tools/libspirv.hpp>

#include <algorithm>
#include <map>
#include <optional>
#include <regex>
#include <sstream>

namespace ommx::test {

namespace {

enum class Kind { kCheck, kNext, kNot, kDag };

const char* nameOf(Kind k) {
  switch (k) {
    case Kind::kCheck:
      return "CHECK";
    case Kind::kNext:
      return "CHECK-NEXT";
    case Kind::kNot:
      return "CHECK-NOT";
    case Kind::kDag:
      return "CHECK-DAG";
  }
  return "?";
}

struct Directive {
  Kind kind;
  std::string pattern;
  size_t line;  // 1-based, in the checks
};

std::vector<std::string> splitLines(std::string_view text) {
  std::vector<std::string> out;
  size_t at = 0;
  while (at <= text.size()) {
    const size_t end = text.find('\n', at);
    if (end == std::string_view::npos) {
      if (at < text.size()) out.emplace_back(text.substr(at));
      break;
    }
    out.emplace_back(text.substr(at, end - at));
    at = end + 1;
  }
  return out;
}

std::string trim(std::string_view s) {
  const size_t b = s.find_first_not_of(" \t\r");
  if (b == std::string_view::npos) return {};
  const size_t e = s.find_last_not_of(" \t\r");
  return std::string(s.substr(b, e - b + 1));
}

std::vector<Directive> parseDirectives(std::string_view checks) {
  std::vector<Directive> out;
  const std::vector<std::string> lines = splitLines(checks);
  // Longest prefix first: "CHECK:" is not a prefix of the others.
  const std::pair<const char*, Kind> kinds[] = {{"CHECK-NEXT:", Kind::kNext},
                                                {"CHECK-NOT:", Kind::kNot},
                                                {"CHECK-DAG:", Kind::kDag},
                                                {"CHECK:", Kind::kCheck}};
  for (size_t i = 0; i < lines.size(); ++i) {
    const std::string& l = lines[i];
    const size_t semicolon = l.find(';');
    if (semicolon == std::string::npos) continue;
    const std::string rest = trim(std::string_view(l).substr(semicolon + 1));
    for (const auto& [prefix, kind] : kinds)
      if (rest.rfind(prefix, 0) == 0) {
        out.push_back(
            {kind, trim(std::string_view(rest).substr(std::string(prefix).size())), i + 1});
        break;
      }
  }
  return out;
}

std::string escapeRegex(std::string_view literal) {
  std::string out;
  for (char c : literal) {
    if (c == ' ' || c == '\t') {
      if (out.size() < 6 || out.compare(out.size() - 6, 6, "[ \\t]+") != 0) out += "[ \\t]+";
      continue;
    }
    if (std::string_view("\\^$.|?*+()[]{}").find(c) != std::string_view::npos) out += '\\';
    out += c;
  }
  return out;
}

// Capturing groups a user's regex opens: "(" not escaped and not "(?".
size_t groupsIn(std::string_view regex) {
  size_t n = 0;
  for (size_t i = 0; i < regex.size(); ++i) {
    if (regex[i] == '\\') {
      ++i;
      continue;
    }
    if (regex[i] == '(' && (i + 1 >= regex.size() || regex[i + 1] != '?')) ++n;
  }
  return n;
}

// A pattern compiled against the captures made so far.
struct Compiled {
  std::regex regex;
  std::vector<std::pair<std::string, size_t>> captures;  // name -> group index
};

std::optional<Compiled> compile(const std::string& pattern,
                                const std::map<std::string, std::string>& vars,
                                std::string& error) {
  std::string re;
  Compiled c;
  size_t group = 0;
  size_t at = 0;
  while (at < pattern.size()) {
    const size_t open2 = pattern.find("[[", at), open3 = pattern.find("{{", at);
    const size_t open = std::min(open2, open3);
    if (open == std::string::npos) {
      re += escapeRegex(std::string_view(pattern).substr(at));
      break;
    }
    re += escapeRegex(std::string_view(pattern).substr(at, open - at));
    if (open == open3) {
      const size_t close = pattern.find("}}", open + 2);
      if (close == std::string::npos) {
        error = "unterminated {{ in the pattern";
        return std::nullopt;
      }
      const std::string inner = pattern.substr(open + 2, close - open - 2);
      re += "(?:" + inner + ")";
      group += groupsIn(inner);
      at = close + 2;
      continue;
    }
    const size_t close = pattern.find("]]", open + 2);
    if (close == std::string::npos) {
      error = "unterminated [[ in the pattern";
      return std::nullopt;
    }
    const std::string inner = pattern.substr(open + 2, close - open - 2);
    const size_t colon = inner.find(':');
    if (colon == std::string::npos) {
      auto same = std::find_if(c.captures.begin(), c.captures.end(),
                               [&](const auto& capture) { return capture.first == inner; });
      auto v = vars.find(inner);
      if (same != c.captures.end()) {
        re += "\\" + std::to_string(same->second);  // captured earlier in this line
      } else if (v == vars.end()) {
        error = "[[" + inner + "]] is used before it is captured";
        return std::nullopt;
      } else {
        re += escapeRegex(v->second);
      }
    } else {
      const std::string name = inner.substr(0, colon), sub = inner.substr(colon + 1);
      re += "(" + sub + ")";
      c.captures.emplace_back(name, ++group);
      group += groupsIn(sub);
    }
    at = close + 2;
  }
  try {
    c.regex = std::regex(re, std::regex::ECMAScript);
  } catch (const std::regex_error& e) {
    error = std::string("the pattern is not a valid regex (") + e.what() + "): " + re;
    return std::nullopt;
  }
  return c;
}

class Matcher {
 public:
  Matcher(std::string_view output, std::string_view checks)
      : lines_(splitLines(output)), directives_(parseDirectives(checks)) {}

  CheckResult run() {
    if (directives_.empty()) return fail(nullptr, "the checks hold no CHECK directive", 0);
    size_t pos = 0;            // first output line the next check may match
    bool matchedOnce = false;  // for CHECK-NEXT
    std::vector<const Directive*> nots;
    for (size_t d = 0; d < directives_.size();) {
      const Directive& dir = directives_[d];
      if (dir.kind == Kind::kNot) {
        nots.push_back(&dir);
        ++d;
        continue;
      }
      if (dir.kind == Kind::kDag) {
        std::vector<size_t> taken;
        size_t last = pos;
        bool any = false;
        for (; d < directives_.size() && directives_[d].kind == Kind::kDag; ++d) {
          std::string error;
          std::optional<size_t> line = find(directives_[d], pos, lines_.size(), taken, error);
          if (!error.empty()) return fail(&directives_[d], error, pos);
          if (!line) return fail(&directives_[d], "no line matches", pos);
          taken.push_back(*line);
          last = std::max(last, *line);
          any = true;
        }
        // The CHECK-NOTs before the group hold up to its first match.
        size_t first = last;
        for (size_t t : taken) first = std::min(first, t);
        if (CheckResult r = checkNots(nots, pos, first); !r.ok) return r;
        nots.clear();
        if (any) pos = last + 1, matchedOnce = true;
        continue;
      }
      std::string error;
      std::optional<size_t> line;
      if (dir.kind == Kind::kNext) {
        if (!matchedOnce) return fail(&dir, "CHECK-NEXT has no match before it to follow", pos);
        if (pos < lines_.size()) line = find(dir, pos, pos + 1, {}, error);
        if (!error.empty()) return fail(&dir, error, pos);
        if (!line) return fail(&dir, "the next line does not match", pos);
      } else {
        line = find(dir, pos, lines_.size(), {}, error);
        if (!error.empty()) return fail(&dir, error, pos);
        if (!line) return fail(&dir, "no line matches", pos);
      }
      if (CheckResult r = checkNots(nots, pos, *line); !r.ok) return r;
      nots.clear();
      pos = *line + 1;
      matchedOnce = true;
      ++d;
    }
    if (CheckResult r = checkNots(nots, pos, lines_.size()); !r.ok) return r;
    return {true, {}};
  }

 private:
  // The first line in [from, to), not in `taken`, that matches; captures are
  // recorded from it.
  std::optional<size_t> find(const Directive& dir, size_t from, size_t to,
                             const std::vector<size_t>& taken, std::string& error) {
    std::optional<Compiled> c = compile(dir.pattern, vars_, error);
    if (!c) return std::nullopt;
    for (size_t i = from; i < to && i < lines_.size(); ++i) {
      if (std::find(taken.begin(), taken.end(), i) != taken.end()) continue;
      std::smatch m;
      if (!std::regex_search(lines_[i], m, c->regex)) continue;
      for (const auto& [name, group] : c->captures) vars_[name] = m[group].str();
      return i;
    }
    return std::nullopt;
  }

  CheckResult checkNots(const std::vector<const Directive*>& nots, size_t from, size_t to) {
    for (const Directive* n : nots) {
      std::string error;
      std::optional<Compiled> c = compile(n->pattern, vars_, error);
      if (!c) return fail(n, error, from);
      if (!c->captures.empty()) return fail(n, "a CHECK-NOT cannot capture", from);
      for (size_t i = from; i < to && i < lines_.size(); ++i)
        if (std::regex_search(lines_[i], c->regex))
          return fail(n, "output line " + std::to_string(i + 1) + " matches: " + lines_[i], from);
    }
    return {true, {}};
  }

  CheckResult fail(const Directive* dir, const std::string& why, size_t pos) const {
    std::ostringstream s;
    if (dir)
      s << "check line " << dir->line << ": ; " << nameOf(dir->kind) << ": " << dir->pattern
        << "\n  " << why << "\n";
    else
      s << why << "\n";
    if (pos == 0)
      s << "  matching stopped at the start of the output\n";
    else
      s << "  matching stopped after output line " << pos << ": " << lines_[pos - 1] << "\n";
    s << "output:\n";
    for (size_t i = 0; i < lines_.size(); ++i)
      s << (i + 1 == pos ? ">" : " ") << (i + 1) << ": " << lines_[i] << "\n";
    return {false, s.str()};
  }

  std::vector<std::string> lines_;
  std::vector<Directive> directives_;
  std::map<std::string, std::string> vars_;
};

}  // namespace

CheckResult matchChecks(std::string_view output, std::string_view checks) {
  return Matcher(output, checks).run();
}

std::vector<uint32_t> assemble(const std::string& text, uint32_t version) {
  spvtools::SpirvTools tools(SPV_ENV_UNIVERSAL_1_6);
  std::string errors;
  tools.SetMessageConsumer(
      [&](spv_message_level_t, const char*, const spv_position_t& p, const char* m) {
        errors += "line " + std::to_string(p.line + 1) + ": " + m + "\n";
      });
  std::vector<uint32_t> words;
  EXPECT_TRUE(tools.Assemble(text, &words, SPV_TEXT_TO_BINARY_OPTION_NONE)) << errors;
  if (words.size() > 1) words[1] = version;
  return words;
}

std::string disassemble(std::span<const uint32_t> words, bool friendlyNames) {
  spvtools::SpirvTools tools(SPV_ENV_UNIVERSAL_1_6);
  std::string errors;
  tools.SetMessageConsumer(
      [&](spv_message_level_t, const char*, const spv_position_t& p, const char* m) {
        errors += "word " + std::to_string(p.index) + ": " + m;
      });
  std::string text;
  if (!tools.Disassemble(words.data(), words.size(), &text,
                         (friendlyNames ? SPV_BINARY_TO_TEXT_OPTION_FRIENDLY_NAMES : 0u) |
                             SPV_BINARY_TO_TEXT_OPTION_NO_HEADER))
    return "<disassembly failed: " + errors + ">";
  return text;
}

::testing::AssertionResult spirvMatches(std::span<const uint32_t> words, std::string_view checks) {
  const std::string text = disassemble(words);
  if (text.rfind("<disassembly failed", 0) == 0) return ::testing::AssertionFailure() << text;
  CheckResult r = matchChecks(text, checks);
  if (r.ok) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << r.message;
}

std::vector<std::vector<std::string>> instructionsOf(std::string_view text,
                                                     std::string_view opcode) {
  std::vector<std::vector<std::string>> out;
  for (const std::string& line : splitLines(text)) {
    std::istringstream in(line);
    std::vector<std::string> tokens;
    for (std::string t; in >> t;) tokens.push_back(t);
    const size_t at = tokens.size() > 2 && tokens[1] == "=" ? 2 : 0;
    if (tokens.size() > at && tokens[at] == opcode) out.push_back(std::move(tokens));
  }
  return out;
}

}  // namespace ommx::test
