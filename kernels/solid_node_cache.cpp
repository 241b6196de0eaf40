#include "kernels/solid_node_cache.h"

#include <cstring>

namespace decant::kernels {

bool SolidNodeCache::try_acquire(const Pose& pose, double h) {
  bool expected = false;
  if (!busy_.compare_exchange_strong(expected, true, std::memory_order_acquire)) return false;
  const std::array<double, 8> key{pose.rotation.w(), pose.rotation.x(), pose.rotation.y(), pose.rotation.z(),
                                  pose.translation.x(), pose.translation.y(), pose.translation.z(), h};
  // Bit for bit: a pose that differs in the last bit samples other values.
  if (!keyed_ || std::memcmp(key.data(), key_.data(), sizeof key) != 0 || blocks_.size() > kMaxBlocks) {
    blocks_.clear();
    key_ = key;
    keyed_ = true;
  }
  return true;
}

void SolidNodeCache::release() { busy_.store(false, std::memory_order_release); }

SolidNodeBlock* SolidNodeCache::block(const Int3& origin) {
  const uint64_t k = pack_block({block_of(origin.x), block_of(origin.y), block_of(origin.z)});
  std::unique_ptr<SolidNodeBlock>& e = blocks_[k];
  if (!e) {
    e = std::make_unique<SolidNodeBlock>();
    e->origin = origin;
  }
  return e->origin == origin ? e.get() : nullptr;
}

}  // namespace decant::kernels
