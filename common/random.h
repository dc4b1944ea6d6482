// Seeding and the small, fast random generator that every component shares.
//
// A random stream is named by its coordinates, e.g. (run seed, actor id, env
// index) or (seed, critic index, update index); DeriveSeed hashes them into one
// 64-bit seed, so streams never depend on thread or process counts.
#pragma once

#include <cmath>
#include <cstdint>
#include <initializer_list>

namespace desac::common {

// SplitMix64's finaliser: a bijective mix of 64 bits.
constexpr uint64_t Mix64(uint64_t z) {
  z += 0x9e3779b97f4a7c15ULL;
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

// The seed of the stream with the given coordinates; order matters.
constexpr uint64_t DeriveSeed(std::initializer_list<uint64_t> coordinates) {
  uint64_t h = 0x6a09e667f3bcc908ULL;
  for (uint64_t c : coordinates) h = Mix64(h ^ Mix64(c));
  return h;
}

// State of xoshiro128+ (Blackman & Vigna): 32-bit lanes only, so a loop over
// many generators stored side by side vectorises.
struct Xoshiro128State {
  uint32_t s0, s1, s2, s3;
};

// Expands a 64-bit seed into a valid (never all-zero) state.
constexpr Xoshiro128State SeedXoshiro128(uint64_t seed) {
  const uint64_t a = Mix64(seed);
  const uint64_t b = Mix64(seed ^ 0xd1b54a32d192ed03ULL);
  Xoshiro128State s{static_cast<uint32_t>(a), static_cast<uint32_t>(a >> 32), static_cast<uint32_t>(b),
                    static_cast<uint32_t>(b >> 32)};
  if ((s.s0 | s.s1 | s.s2 | s.s3) == 0) s.s0 = 1;
  return s;
}

// Advances the state given as four words and returns the next output.
inline uint32_t Xoshiro128Next(uint32_t& s0, uint32_t& s1, uint32_t& s2, uint32_t& s3) {
  const uint32_t result = s0 + s3;
  const uint32_t t = s1 << 9;
  s2 ^= s0;
  s3 ^= s1;
  s1 ^= s2;
  s0 ^= s3;
  s2 ^= t;
  s3 = (s3 << 11) | (s3 >> 21);
  return result;
}

// A uniform float in [0, 1) from the top 24 bits of one output.
inline float UniformFromBits(uint32_t bits) { return static_cast<float>(static_cast<int32_t>(bits >> 8)) * 0x1p-24f; }

// One generator as an object, for scalar code. Not thread-safe.
class Random {
 public:
  explicit Random(uint64_t seed) : state_(SeedXoshiro128(seed)) {}

  uint32_t NextU32() { return Xoshiro128Next(state_.s0, state_.s1, state_.s2, state_.s3); }
  // Uniform in [0, 1).
  float Uniform() { return UniformFromBits(NextU32()); }
  // Uniform in [lo, hi).
  float Uniform(float lo, float hi) { return lo + (hi - lo) * Uniform(); }
  // Standard normal (Box-Muller on two outputs; the pair's second value is dropped).
  float Normal() {
    const double u1 = 1.0 - static_cast<double>(Uniform());  // (0, 1]: log stays finite
    const double u2 = Uniform();
    return static_cast<float>(std::sqrt(-2.0 * std::log(u1)) * std::cos(6.283185307179586 * u2));
  }

  // Where the stream is, so that a saved one goes on where it stopped.
  Xoshiro128State state() const { return state_; }
  void set_state(const Xoshiro128State& state) { state_ = state; }

 private:
  Xoshiro128State state_;
};

}  // namespace desac::common
