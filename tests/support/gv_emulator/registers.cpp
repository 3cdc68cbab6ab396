#include "gv_emulator/registers.h"

#include <algorithm>

namespace omnicap::test::gv {

void RegisterSpace::set(std::uint32_t address, std::uint32_t value) {
  const std::lock_guard lock(mutex_);
  registers_[address] = value;
}

std::uint32_t RegisterSpace::get(std::uint32_t address) const {
  const std::lock_guard lock(mutex_);
  const auto it = registers_.find(address);
  return it == registers_.end() ? 0 : it->second;
}

void RegisterSpace::set_string(std::uint32_t address, const std::string& text, std::size_t size) {
  std::vector<std::uint8_t> bytes(size, 0);
  std::copy_n(text.begin(), std::min(text.size(), size - 1), bytes.begin());
  for (std::size_t i = 0; i < size; i += 4)
    set(address + static_cast<std::uint32_t>(i), get32(&bytes[i]));
}

void RegisterSpace::map_memory(std::uint32_t address, std::vector<std::uint8_t> bytes) {
  const std::lock_guard lock(mutex_);
  memory_at_ = address;
  memory_ = std::move(bytes);
  memory_.resize((memory_.size() + 3) / 4 * 4, 0);
}

bool RegisterSpace::exists(std::uint32_t address) const {
  return registers_.contains(address) ||
         (address >= memory_at_ && address < memory_at_ + memory_.size());
}

Status RegisterSpace::read(std::uint32_t address, std::uint32_t& value) const {
  if (address % 4 != 0) return Status::bad_alignment;
  const std::lock_guard lock(mutex_);
  if (const auto it = registers_.find(address); it != registers_.end()) {
    value = it->second;
    return Status::success;
  }
  if (address >= memory_at_ && address + 4 <= memory_at_ + memory_.size()) {
    value = get32(&memory_[address - memory_at_]);
    return Status::success;
  }
  return Status::invalid_address;
}

Status RegisterSpace::write(std::uint32_t address, std::uint32_t value) {
  if (address % 4 != 0) return Status::bad_alignment;
  {
    const std::lock_guard lock(mutex_);
    if (!registers_.contains(address)) return Status::invalid_address;
    if (read_only_.contains(address)) return Status::write_protect;
  }
  if (on_write_) {
    const Status s = on_write_(address, value);
    if (s != Status::success) return s;
  }
  set(address, value);
  return Status::success;
}

Status RegisterSpace::read_memory(std::uint32_t address, std::uint32_t size,
                                  std::vector<std::uint8_t>& out) const {
  if (address % 4 != 0 || size % 4 != 0) return Status::bad_alignment;
  if (size > 536) return Status::invalid_parameter;
  out.assign(size, 0);
  for (std::uint32_t i = 0; i < size; i += 4) {
    std::uint32_t v = 0;
    const Status s = read(address + i, v);
    if (s != Status::success) return s;
    put32(&out[i], v);
  }
  return Status::success;
}

Status RegisterSpace::write_memory(std::uint32_t address, std::span<const std::uint8_t> bytes) {
  if (address % 4 != 0 || bytes.size() % 4 != 0) return Status::bad_alignment;
  for (std::size_t i = 0; i < bytes.size(); i += 4) {
    const Status s = write(address + static_cast<std::uint32_t>(i), get32(&bytes[i]));
    if (s != Status::success) return s;
  }
  return Status::success;
}

}  // namespace omnicap::test::gv
