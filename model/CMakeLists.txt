# The only library besides learner/ that compiles against torch; torch is
# linked privately, so nothing that uses Agent parses torch headers.
# The networks' options and the algorithm registry, without torch.
desac_library(desac_model_options
  SOURCES model_options.cc
  DEPS desac_common absl::status absl::statusor fmt::fmt)

# A checkpoint file's bytes checked before torch reads them (no torch).
desac_library(desac_checkpoint_file
  SOURCES checkpoint_file.cc
  DEPS absl::status fmt::fmt ZLIB::ZLIB)

desac_library(desac_model
  SOURCES networks.cc agent.cc iqn_head.cc
  DEPS desac_model_options desac_checkpoint_file desac_common absl::status absl::statusor fmt::fmt)
target_link_libraries(desac_model PRIVATE ${TORCH_LIBRARIES} nlohmann_json::nlohmann_json)
# The fused critic head: built per instruction set (target_clones) and relies
# on FMA contraction in the products; it includes no torch. -Wno-psabi: GCC
# warns that its 512-bit vector helpers would pass differently across an ABI
# boundary, and they never cross one (internal, inlined).
set_source_files_properties(iqn_head.cc PROPERTIES COMPILE_OPTIONS "-O3;-ffp-contract=fast;-Wno-psabi")

# The policy's forward pass without LibTorch (Eigen), for actors.
desac_library(desac_eigen_policy
  SOURCES eigen_policy.cc
  DEPS desac_model_options desac_common Eigen3::Eigen absl::status absl::statusor fmt::fmt)
