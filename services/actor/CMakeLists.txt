# The actor: voxelizer, language-conditioned voxel policy (LibTorch), training, batched gRPC serving.
# Three libraries so that serving does not carry training: behact_actor (inference),
# behact_actor_training (the trainer and its data) and behact_actor_service (the gRPC service).

# Inference: presets, voxelizer, networks, checkpoints, predict and decode.
add_library(behact_actor
  actor_config.cc
  c2farm.cc
  checkpoint.cc
  conv_kernels.cc
  fast_ops.cc
  network.cc
  policy.cc
  row_parallel.cc
  runtime_tuning.cc
  text_encoder.cc
  tool_state.cc
  voxelizer.cc
)
target_link_libraries(behact_actor
  PUBLIC behact_common nlohmann_json::nlohmann_json
  PRIVATE behact_kinematics behact_torch OpenMP::OpenMP_CXX)

# Training: behavior cloning, its augmentation, and the synthetic demonstrations tests and
# benchmarks render.
add_library(behact_actor_training
  augmentation.cc
  synthetic_scene.cc
  trainer.cc
)
target_link_libraries(behact_actor_training
  PUBLIC behact_actor behact_demos
  PRIVATE behact_charts behact_torch OpenMP::OpenMP_CXX)

# Serving: the dynamic batcher, its metrics and the gRPC service.
add_library(behact_actor_service actor_service.cc batcher.cc metrics.cc)
target_link_libraries(behact_actor_service PUBLIC behact_actor PRIVATE behact_wire behact_actor_proto gRPC::grpc++)

add_executable(behact-actor main.cc)
target_link_libraries(behact-actor PRIVATE behact_actor_service behact_httplib gRPC::grpc++ behact_grpc_security)

add_executable(actor_synthetic_data synthetic_data_main.cc)
target_link_libraries(actor_synthetic_data PRIVATE behact_actor_training)

add_executable(bench_voxelizer bench_voxelizer.cc)
target_link_libraries(bench_voxelizer PRIVATE behact_actor_training behact_pcl)

behact_test(actor_unit_test
  SOURCES voxelizer_test.cc batcher_test.cc row_parallel_test.cc conv_kernels_test.cc
  LIBS behact_actor_training behact_actor_service)
behact_test(actor_policy_test
  SOURCES policy_test.cc
  LIBS behact_actor_training behact_actor_service behact_wire behact_actor_proto behact_torch gRPC::grpc++)
behact_test(actor_train_test
  SOURCES train_test.cc
  LIBS behact_actor_training behact_torch)

add_executable(bench_actor bench_actor.cc)
target_link_libraries(bench_actor
  PRIVATE behact_actor_service behact_actor_training behact_wire behact_actor_proto gRPC::grpc++)

# The voxelizer's hot loops at -O3, loops aligned so that their speed does not depend on where the
# linker puts them (bench_voxelizer; services/actor/README.md).
set_source_files_properties(voxelizer.cc PROPERTIES COMPILE_OPTIONS "-O3;-falign-functions=64;-falign-loops=64")

# Developer tool: Predict by batch size and one training step, optionally as profiler traces.
add_executable(profile_actor profile_actor.cc)
target_link_libraries(profile_actor PRIVATE behact_actor_training behact_torch)

# A model's predictions next to the recorded targets, per keyframe, or its priors per instruction
# (a diagnostic; the latter reads the network, hence LibTorch's headers).
add_executable(inspect_actor inspect_actor.cc)
target_link_libraries(inspect_actor PRIVATE behact_actor behact_demos behact_torch)
