#pragma once

// Reads a telemetry CSV back: the `#` lines before the header, the header, the rows, and the
// last `#` line after the rows (the trailer).

#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

namespace flexctl::runtime::test {

struct Csv {
  std::vector<std::string> comments;  // before the header
  std::vector<std::string> header;
  std::vector<std::vector<std::string>> rows;
  std::vector<std::string> tail;  // `#` lines after the rows
  std::string trailer;            // the last line of the file

  [[nodiscard]] std::size_t column(const std::string& name) const {
    const auto it = std::find(header.begin(), header.end(), name);
    EXPECT_NE(it, header.end()) << "no column " << name;
    return static_cast<std::size_t>(it - header.begin());
  }
  [[nodiscard]] std::string comment_value(const std::string& prefix) const {
    for (const std::string& c : comments) {
      if (c.rfind(prefix, 0) == 0) return c.substr(prefix.size());
    }
    return {};
  }
  [[nodiscard]] bool has_comment(const std::string& line) const {
    return std::find(comments.begin(), comments.end(), line) != comments.end();
  }
};

inline std::vector<std::string> split(const std::string& line) {
  std::vector<std::string> out;
  std::stringstream ss(line);
  std::string cell;
  while (std::getline(ss, cell, ',')) out.push_back(cell);
  if (!line.empty() && line.back() == ',') out.emplace_back();
  return out;
}

inline Csv read_csv(const std::filesystem::path& file) {
  Csv csv;
  std::ifstream in(file);
  EXPECT_TRUE(in.good()) << "cannot open " << file;
  std::string line;
  while (std::getline(in, line)) {
    if (!line.empty() && line[0] == '#') {
      (csv.header.empty() ? csv.comments : csv.tail).push_back(line);
    } else if (csv.header.empty()) {
      csv.header = split(line);
    } else {
      EXPECT_TRUE(csv.tail.empty()) << "row after the trailer: " << line;
      csv.rows.push_back(split(line));
    }
    csv.trailer = line;
  }
  return csv;
}

}  // namespace flexctl::runtime::test
