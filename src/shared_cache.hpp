// A process-wide cache of immutable values that several runs of a study would each make from
// the same inputs (the bounds check's load blocks, the trolley feedforward's table): the last
// kKept kept, looked up under one mutex, each made outside it. Two threads that miss at once
// may both make one; the first inserted is kept and returned to both, so a key has one entry.
#pragma once

#include <cstddef>
#include <deque>
#include <memory>
#include <mutex>
#include <utility>

namespace wiresim::detail {

template <class Key, class Value, std::size_t kKept>
class SharedCache {
 public:
  /// The value for a key that `same` finds equal to `key`, or make()'s (a shared_ptr<const
  /// Value>), then kept.
  template <class Same, class Make>
  std::shared_ptr<const Value> get(const Key& key, Same same, Make make) {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (auto v = find(key, same)) return v;
    }
    std::shared_ptr<const Value> made = make();
    std::lock_guard<std::mutex> lock(mutex_);
    if (auto v = find(key, same)) return v;
    entries_.emplace_back(key, made);
    if (entries_.size() > kKept) entries_.pop_front();
    return made;
  }

 private:
  template <class Same>
  std::shared_ptr<const Value> find(const Key& key, Same& same) const {
    for (const auto& [k, v] : entries_)
      if (same(k, key)) return v;
    return nullptr;
  }
  std::mutex mutex_;
  std::deque<std::pair<Key, std::shared_ptr<const Value>>> entries_;
};

}  // namespace wiresim::detail
