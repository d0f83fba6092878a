#include "jointkin/model/chain_trial.hpp"

#include <algorithm>
#include <fstream>

#include "jointkin/error.hpp"
#include "jointkin/io/text_file.hpp"

namespace jointkin {

namespace {

std::size_t sensorIndex(const std::string& name, const std::vector<std::string>& names,
                        const std::string& what, long line) {
  const auto it = std::find(names.begin(), names.end(), name);
  if (it == names.end()) {
    std::string known;
    for (const auto& n : names) known += (known.empty() ? "" : ", ") + n;
    throw InputError(what, line, 0, "unknown sensor '" + name + "' (the trial has " + known + ")");
  }
  return static_cast<std::size_t>(it - names.begin());
}

}  // namespace

ImuTrial ChainTrial::pairNamed(const std::string& a, const std::string& b) const {
  return pair(sensorIndex(a, names, source, 0), sensorIndex(b, names, source, 0));
}

std::string sensorNameProblem(const std::string& name) {
  if (name.empty()) return "an empty sensor name";
  for (unsigned char c : name) {
    if (c < 0x20 || c == 0x7f) return "a control character (a newline or tab) in sensor name '" + name + "'";
    if (c == '/' || c == '\\') return "a '/' or '\\' in sensor name '" + name + "' (names become file names)";
    if (c == ' ' || c == ',' || c == '=') return "a space, ',' or '=' in sensor name '" + name + "'";
  }
  if (name == "." || name.find("..") != std::string::npos) {
    return "'..' or '.' as sensor name '" + name + "' (names become file names)";
  }
  return "";
}

ChainTrial selectSensors(const ChainTrial& trial, const std::vector<std::string>& keep,
                         const std::string& what) {
  for (const auto& k : keep) sensorIndex(k, trial.names, what, 0);
  ChainTrial out;
  out.source = trial.source;
  out.t = trial.t;
  out.rate_hz = trial.rate_hz;
  for (std::size_t i = 0; i < trial.sensors(); ++i) {
    if (std::find(keep.begin(), keep.end(), trial.names[i]) == keep.end()) continue;
    out.names.push_back(trial.names[i]);
    out.acc.push_back(trial.acc[i]);
    out.gyr.push_back(trial.gyr[i]);
  }
  return out;
}

ChainSpec orderTree(std::vector<ChainLink> links, std::size_t n,
                    const std::vector<std::string>& names, const std::string& what) {
  if (n < 2) throw InputError(what, 0, 0, "a chain needs at least two sensors");
  std::vector<int> parents(n, 0);
  for (const auto& l : links) {
    if (l.parent == l.child) {
      throw InputError(what, 0, 0, "sensor '" + names[l.parent] + "' is joined to itself");
    }
    if (++parents[l.child] > 1) {
      throw InputError(what, 0, 0,
                       "sensor '" + names[l.child] + "' is the child of two joints (a tree has one parent per segment)");
    }
  }
  std::vector<std::size_t> roots;
  for (std::size_t i = 0; i < n; ++i) {
    if (parents[i] == 0) roots.push_back(i);
  }
  if (links.size() != n - 1 || roots.size() != 1) {
    std::string loose;
    for (std::size_t i = 0; i < n; ++i) {
      const bool joined = std::any_of(links.begin(), links.end(), [i](const ChainLink& l) {
        return l.parent == i || l.child == i;
      });
      if (!joined) loose += (loose.empty() ? "" : ", ") + names[i];
    }
    throw InputError(what, 0, 0,
                     "the joints must join all " + std::to_string(n) + " sensors into one tree (" +
                         std::to_string(n - 1) + " joints, one root); got " +
                         std::to_string(links.size()) + " joints" +
                         (loose.empty() ? "" : ", not joined: " + loose));
  }
  ChainSpec spec;
  spec.root = roots.front();
  // Parents first: breadth-first from the root.
  std::vector<char> reached(n, 0);
  reached[spec.root] = 1;
  std::vector<std::size_t> frontier = {spec.root};
  while (!frontier.empty()) {
    std::vector<std::size_t> next;
    for (std::size_t p : frontier) {
      for (const auto& l : links) {
        if (l.parent == p && !reached[l.child]) {
          reached[l.child] = 1;
          spec.joints.push_back(l);
          next.push_back(l.child);
        }
      }
    }
    frontier = std::move(next);
  }
  if (spec.joints.size() != links.size()) {
    throw InputError(what, 0, 0, "the joints form a cycle: a tree has none");
  }
  return spec;
}

ChainSpec parseChain(const std::string& text, const std::vector<std::string>& names,
                     const std::string& what) {
  return chainFromNames(splitFields(text, ','), names, what);
}

ChainSpec chainOf(ChainTrial& trial, std::vector<std::string> order, const std::string& what) {
  if (order.empty()) order = trial.names;
  if (order.size() >= 2 && order.size() < trial.sensors()) trial = selectSensors(trial, order, what);
  return chainFromNames(order, trial.names, what);
}

ChainSpec treeOf(const std::vector<std::pair<std::string, std::string>>& links,
                 const std::vector<std::string>& names, const std::string& what) {
  std::vector<ChainLink> idx;
  for (const auto& [parent, child] : links) {
    idx.push_back({sensorIndex(parent, names, what, 0), sensorIndex(child, names, what, 0)});
  }
  return orderTree(std::move(idx), names.size(), names, what);
}

ChainSpec chainFromNames(const std::vector<std::string>& parts, const std::vector<std::string>& names,
                         const std::string& what) {
  std::vector<std::size_t> idx;
  for (const auto& p : parts) {
    const std::size_t i = sensorIndex(p, names, what, 0);
    if (std::find(idx.begin(), idx.end(), i) != idx.end()) {
      throw InputError(what, 0, 0, "sensor '" + p + "' appears twice in the chain");
    }
    idx.push_back(i);
  }
  if (idx.size() < 2) throw InputError(what, 0, 0, "a chain needs at least two sensors");
  if (idx.size() != names.size()) {
    std::string left;
    for (std::size_t i = 0; i < names.size(); ++i) {
      if (std::find(idx.begin(), idx.end(), i) == idx.end()) left += (left.empty() ? "" : ", ") + names[i];
    }
    throw InputError(what, 0, 0, "the chain leaves out sensor(s) " + left +
                                     " of the trial (name every sensor once)");
  }
  std::vector<ChainLink> links;
  for (std::size_t k = 1; k < idx.size(); ++k) links.push_back({idx[k - 1], idx[k]});
  return orderTree(std::move(links), names.size(), names, what);
}

ChainSpec readTreeFile(const std::string& path, const std::vector<std::string>& names) {
  std::ifstream in = openInputFile(path);
  std::vector<ChainLink> links;
  std::string text;
  long line = 0;
  while (nextContentLine(in, text, line, path)) {
    std::replace(text.begin(), text.end(), '\t', ' ');
    std::vector<std::string> f;
    for (const auto& w : splitFields(text, ' ')) {
      if (!w.empty()) f.push_back(w);
    }
    if (f.size() != 2) {
      throw InputError(path, line, 1, "expected 'parent child' (two sensor names), got " +
                                          std::to_string(f.size()) + " fields");
    }
    links.push_back({sensorIndex(f[0], names, path, line), sensorIndex(f[1], names, path, line)});
  }
  return orderTree(std::move(links), names.size(), names, path);
}

}  // namespace jointkin
