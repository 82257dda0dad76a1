// SPDX-License-Identifier: MIT
#pragma once
// Strict TOML configuration reading (toml++): every key is known, every value is range-checked, and every
// error names the file, the line and the key. Start-up only; never on the real-time path.
#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include "drivers/protocol.hpp"

namespace toml {
inline namespace v3 {
class table;
}
}  // namespace toml

namespace gripforce::drv {

/// A configuration error; what() is "file:line:column: key: message".
class ConfigError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// One table of a parsed TOML document. Reads keys and checks them; finish() rejects any key not read.
class ConfigTable {
 public:
  /// Parse a whole file; throws ConfigError on a syntax error (with its line) or an unreadable file.
  static ConfigTable parseFile(const std::string& path);
  /// Parse text (tests, --check-config on stdin); `path` only names it in errors.
  static ConfigTable parseText(std::string_view text, const std::string& path);

  ~ConfigTable();
  ConfigTable(ConfigTable&&) noexcept;
  ConfigTable& operator=(ConfigTable&&) noexcept;

  [[nodiscard]] bool has(std::string_view key) const;
  /// The sub-table `key`; an empty table if absent; ConfigError if present but not a table.
  [[nodiscard]] ConfigTable table(std::string_view key);

  // Optional keys: `value` keeps its default when the key is absent. Present values must be of the right type
  // and in [min, max] or a ConfigError names the key.
  void read(std::string_view key, double& value, double min, double max);
  void read(std::string_view key, std::int64_t& value, std::int64_t min, std::int64_t max);
  void read(std::string_view key, std::uint32_t& value, std::uint32_t min, std::uint32_t max);
  void read(std::string_view key, std::uint8_t& value, std::uint8_t min, std::uint8_t max);
  void read(std::string_view key, bool& value);
  void read(std::string_view key, std::string& value);
  /// A string that must be one of `choices`; returns its index (or `current` if absent).
  std::size_t readChoice(std::string_view key, const std::vector<std::string_view>& choices,
                         std::size_t current);

  /// Throws ConfigError naming the first key of this table (and of sub-tables never opened) that was not
  /// read.
  void finish() const;

  /// "file:line:col: [table.]key: message" for a key of this table (its position if present, else the
  /// table's).
  [[nodiscard]] std::string where(std::string_view key) const;
  [[nodiscard]] const std::string& path() const { return *path_; }

 private:
  struct Doc;
  ConfigTable(std::shared_ptr<Doc> doc, const toml::table* table, std::string prefix);
  [[noreturn]] void fail(std::string_view key, const std::string& message) const;

  std::shared_ptr<Doc> doc_;
  std::shared_ptr<const std::string> path_;
  const toml::table* table_;
  std::string prefix_;
  std::shared_ptr<std::vector<std::string>> used_;
};

/// Read the [protocol] table (docs/protocol.md) into `config` (its defaults are the default protocol).
void readProtocolConfig(ConfigTable& table, ProtocolConfig& config);

}  // namespace gripforce::drv
