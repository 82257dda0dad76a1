// SPDX-License-Identifier: MIT
#include "drivers/config_toml.hpp"

#include <sys/stat.h>
#include <toml++/toml.h>
#include <algorithm>
#include <cstddef>
#include <fstream>
#include <sstream>
#include <string>

namespace gripforce::drv {

struct ConfigTable::Doc {
  toml::table root;
  // Keys read anywhere in the document, as full dotted paths, so finish() on a parent sees its children used.
  std::vector<std::string> used;
};

namespace {
std::string position(const std::string& path, const toml::source_region& src) {
  std::ostringstream out;
  out << path;
  if (src.begin.line > 0) out << ':' << src.begin.line << ':' << src.begin.column;
  return out.str();
}
/// toml++ 3.3.0 (Debian 12) reaches TOML_UNREACHABLE, undefined behaviour (an abort under UBSan), when it
/// tests a non-ASCII character for whitespace: U+00A1..U+0499, U+2FEE..U+33E7 and U+FAE6..U+FEFE, less the
/// real spaces, fall into the default of a switch in is_non_ascii_horizontal_whitespace (upstream issue 295,
/// fixed after 3.3.0). It tests for whitespace outside strings and comments (`ki² = 1`, `a = 1²`) and, in
/// a multi-line basic string, after a backslash (`"""\²"""`) and after a line-ending backslash. TOML 1.0
/// allows non-ASCII characters only in strings and comments, so refusing them at those places first refuses
/// no valid document. Throws ConfigError "path:line:column: ..." (column in characters, as toml++ counts).
void refuseCharactersTomlppCannotTest(std::string_view text, const std::string& path) {
  std::size_t line = 1;
  std::size_t line_start = 0;
  const auto refuse = [&](std::size_t at, const char* where) {
    std::size_t column = 1;
    for (std::size_t k = line_start; k < at; ++k)
      column += (static_cast<unsigned char>(text[k]) & 0xC0) != 0x80;
    throw ConfigError(path + ":" + std::to_string(line) + ":" + std::to_string(column) +
                      ": a non-ASCII character " + where +
                      " (TOML allows them only inside strings and comments)");
  };
  const auto at = [&](std::size_t k) { return k < text.size() ? text[k] : '\0'; };
  const auto high = [&](std::size_t k) { return (static_cast<unsigned char>(at(k)) & 0x80) != 0; };
  const auto newline = [&](std::size_t k) {
    ++line;
    line_start = k + 1;
  };
  std::size_t i = 0;
  while (i < text.size()) {
    const char c = text[i];
    if (c == '\n') {
      newline(i);
      ++i;
    } else if (c == '#') {  // a comment, to the end of the line
      while (i < text.size() && text[i] != '\n') ++i;
    } else if (c == '"' || c == '\'') {
      const bool multi = at(i + 1) == c && at(i + 2) == c;
      const bool basic = c == '"';
      i += multi ? 3 : 1;
      while (i < text.size()) {
        const char d = text[i];
        if (d == '\n') {
          newline(i);
          ++i;
          if (!multi) break;  // an unterminated string: toml++ reports it
        } else if (basic && d == '\\') {
          ++i;
          if (multi && high(i)) refuse(i, "right after a backslash");
          if (multi && (at(i) == ' ' || at(i) == '\t' || at(i) == '\r' || at(i) == '\n')) {
            while (at(i) == ' ' || at(i) == '\t' || at(i) == '\r' || at(i) == '\n') {
              if (at(i) == '\n') newline(i);
              ++i;
            }
            if (high(i)) refuse(i, "after a line-ending backslash");
          } else if (i < text.size()) {
            if (text[i] == '\n') newline(i);
            ++i;
          }
        } else if (d == c && (!multi || (at(i + 1) == c && at(i + 2) == c))) {
          i += multi ? 3 : 1;
          for (int extra = 0; multi && extra < 2 && at(i) == c; ++extra) ++i;  // `""""` ends with a quote
          break;
        } else {
          ++i;
        }
      }
    } else if ((static_cast<unsigned char>(c) & 0x80) != 0) {
      refuse(i, "outside a string or comment");
    } else {
      ++i;
    }
  }
}

}  // namespace

ConfigTable ConfigTable::parseText(std::string_view text, const std::string& path) {
  refuseCharactersTomlppCannotTest(text, path);
  auto doc = std::make_shared<Doc>();
  try {
    doc->root = toml::parse(text, path);
  } catch (const toml::parse_error& e) {
    throw ConfigError(position(path, e.source()) + ": " + std::string(e.description()));
  }
  ConfigTable t(doc, &doc->root, "");
  t.path_ = std::make_shared<const std::string>(path);
  return t;
}

ConfigTable ConfigTable::parseFile(const std::string& path) {
  // A directory would read as an empty file (all defaults, "OK"), and a FIFO would block the caller.
  struct stat st {};
  if (::stat(path.c_str(), &st) == 0 && !S_ISREG(st.st_mode)) {
    throw ConfigError(
        path + (S_ISDIR(st.st_mode) ? ": is a directory, not a configuration file" : ": not a regular file"));
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) throw ConfigError(path + ": cannot open configuration file");
  std::ostringstream text;
  text << in.rdbuf();
  return parseText(text.str(), path);
}

ConfigTable::ConfigTable(std::shared_ptr<Doc> doc, const toml::table* table, std::string prefix)
    : doc_(std::move(doc)), table_(table), prefix_(std::move(prefix)) {}
ConfigTable::~ConfigTable() = default;
ConfigTable::ConfigTable(ConfigTable&&) noexcept = default;
ConfigTable& ConfigTable::operator=(ConfigTable&&) noexcept = default;

std::string ConfigTable::where(std::string_view key) const {
  const toml::node* node = table_ != nullptr ? table_->get(key) : nullptr;
  const toml::source_region src =
      node != nullptr ? node->source() : (table_ ? table_->source() : toml::source_region{});
  return position(*path_, src) + ": " + prefix_ + std::string(key);
}

void ConfigTable::fail(std::string_view key, const std::string& message) const {
  throw ConfigError(where(key) + ": " + message);
}

bool ConfigTable::has(std::string_view key) const { return table_ != nullptr && table_->contains(key); }

ConfigTable ConfigTable::table(std::string_view key) {
  doc_->used.push_back(prefix_ + std::string(key));
  const toml::node* node = table_ != nullptr ? table_->get(key) : nullptr;
  if (node != nullptr && !node->is_table()) fail(key, "must be a table");
  ConfigTable sub(doc_, node != nullptr ? node->as_table() : nullptr, prefix_ + std::string(key) + ".");
  sub.path_ = path_;
  return sub;
}

namespace {
template <typename T>
std::string rangeText(T min, T max) {
  std::ostringstream out;
  out << "must be in [" << +min << ", " << +max << "]";
  return out.str();
}
}  // namespace

void ConfigTable::read(std::string_view key, double& value, double min, double max) {
  doc_->used.push_back(prefix_ + std::string(key));
  if (!has(key)) return;
  const toml::node* n = table_->get(key);
  std::optional<double> v = n->value<double>();  // integers convert to double
  if (!v || !(n->is_floating_point() || n->is_integer())) fail(key, "must be a number");
  if (!(*v >= min && *v <= max)) fail(key, rangeText(min, max));
  value = *v;
}

void ConfigTable::read(std::string_view key, std::int64_t& value, std::int64_t min, std::int64_t max) {
  doc_->used.push_back(prefix_ + std::string(key));
  if (!has(key)) return;
  const toml::node* n = table_->get(key);
  if (!n->is_integer()) fail(key, "must be an integer");
  const std::int64_t v = n->as_integer()->get();
  if (v < min || v > max) fail(key, rangeText(min, max));
  value = v;
}

void ConfigTable::read(std::string_view key, std::uint32_t& value, std::uint32_t min, std::uint32_t max) {
  std::int64_t v = value;
  read(key, v, min, max);
  value = static_cast<std::uint32_t>(v);
}

void ConfigTable::read(std::string_view key, std::uint8_t& value, std::uint8_t min, std::uint8_t max) {
  std::int64_t v = value;
  read(key, v, min, max);
  value = static_cast<std::uint8_t>(v);
}

void ConfigTable::read(std::string_view key, bool& value) {
  doc_->used.push_back(prefix_ + std::string(key));
  if (!has(key)) return;
  const toml::node* n = table_->get(key);
  if (!n->is_boolean()) fail(key, "must be true or false");
  value = n->as_boolean()->get();
}

void ConfigTable::read(std::string_view key, std::string& value) {
  doc_->used.push_back(prefix_ + std::string(key));
  if (!has(key)) return;
  const toml::node* n = table_->get(key);
  if (!n->is_string()) fail(key, "must be a string");
  value = n->as_string()->get();
}

std::size_t ConfigTable::readChoice(std::string_view key, const std::vector<std::string_view>& choices,
                                    std::size_t current) {
  std::string v;
  read(key, v);
  if (!has(key)) return current;
  for (std::size_t i = 0; i < choices.size(); ++i) {
    if (choices[i] == v) return i;
  }
  std::string list;
  for (auto c : choices) list += (list.empty() ? "\"" : ", \"") + std::string(c) + "\"";
  fail(key, "\"" + v + "\" is not one of " + list);
}

void ConfigTable::finish() const {
  if (table_ == nullptr) return;
  for (const auto& [k, node] : *table_) {
    const std::string full = prefix_ + std::string(k.str());
    if (std::find(doc_->used.begin(), doc_->used.end(), full) == doc_->used.end()) {
      throw ConfigError(position(*path_, node.source()) + ": " + full + ": unknown key");
    }
    if (node.is_table()) {
      ConfigTable sub(doc_, node.as_table(), full + ".");
      sub.path_ = path_;
      sub.finish();
    }
  }
}

void readProtocolConfig(ConfigTable& t, ProtocolConfig& c) {
  constexpr std::uint32_t kMaxSff = CAN_SFF_MASK;
  t.read("motor_base_id", c.motor_base_id, 0, kMaxSff - (kMotorCount - 1));
  t.read("sensor_id", c.sensor_id, 0, kMaxSff);
  t.read("force_left_id", c.force_left_id, 0, kMaxSff);
  t.read("force_right_id", c.force_right_id, 0, kMaxSff);
  t.read("position_scale_rad", c.position_scale_rad, 1e-12, 1.0);
  t.read("torque_scale_nm", c.torque_scale_nm, 1e-12, 1.0);
  t.read("force_scale_n", c.force_scale_n, 1e-9, 1.0);
  t.read("sigma_scale_n", c.sigma_scale_n, 1e-9, 1.0);
  t.read("latency_scale_us", c.latency_scale_us, 1e-3, 1e6);
  est::InstrumentMap& m = c.instrument;
  t.read("jaw_left_motor", m.jaw_motor[0], 0, kMotorCount - 1);
  t.read("jaw_right_motor", m.jaw_motor[1], 0, kMotorCount - 1);
  t.read("wrist_motor", m.wrist_motor, 0, kMotorCount - 1);

  // IDs must not collide: a collision would decode one frame kind as another.
  const std::uint32_t motors_end = c.motor_base_id + kMotorCount;
  auto inMotors = [&](std::uint32_t id) { return id >= c.motor_base_id && id < motors_end; };
  const std::pair<const char*, std::uint32_t> singles[] = {
      {"sensor_id", c.sensor_id}, {"force_left_id", c.force_left_id}, {"force_right_id", c.force_right_id}};
  for (std::size_t i = 0; i < 3; ++i) {
    if (inMotors(singles[i].second)) {
      throw ConfigError(t.where(singles[i].first) + ": collides with the motor IDs motor_base_id..+3");
    }
    for (std::size_t j = i + 1; j < 3; ++j) {
      if (singles[i].second == singles[j].second) {
        throw ConfigError(t.where(singles[j].first) + ": same ID as " + singles[i].first);
      }
    }
  }
  if (m.jaw_motor[0] == m.jaw_motor[1]) {
    throw ConfigError(t.where("jaw_right_motor") + ": the two jaws must be driven by different motors");
  }
  if (m.wrist_motor == m.jaw_motor[0] || m.wrist_motor == m.jaw_motor[1]) {
    throw ConfigError(t.where("wrist_motor") + ": the wrist motor cannot also drive a jaw");
  }
}

}  // namespace gripforce::drv
