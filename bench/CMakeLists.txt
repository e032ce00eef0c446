# Benchmarks (not tests): built with the project, run by hand, e.g.
#   build/bench/bench_objective --sizes 100,316,1000 --reps 20 --profile
add_executable(bench_objective bench_objective.c bench_util.c)
target_link_libraries(bench_objective PRIVATE gpdm)

# bench_learn: whole learning runs on the CMU clips (data folder baked in as the default)
add_executable(bench_learn bench_learn.c bench_flops.c bench_util.c)
target_link_libraries(bench_learn PRIVATE gpdm)
target_compile_definitions(bench_learn PRIVATE GPDM_BENCH_DATA_DIR="${GPDM_DATA_DIR}")
add_executable(bench_energy bench_energy.c bench_util.c)
target_link_libraries(bench_energy PRIVATE gpdm)
add_executable(bench_recon bench_recon.c bench_flops.c bench_util.c)
target_link_libraries(bench_recon PRIVATE gpdm)
add_executable(bench_sample bench_sample.c bench_util.c)
target_link_libraries(bench_sample PRIVATE gpdm)
add_executable(bench_plot bench_plot.c)
target_link_libraries(bench_plot PRIVATE gpdm)
# bench_layout: the issue-7 study of per-chain kernel layouts (interleaved double8 vs the
# production forms). Its kernels (bench/cl/layout_study.cl) copy production loops as they
# were then, so it is off by default: -DGPDM_BENCH_LAYOUT=ON builds it and embeds them.
# Its findings are in bench/README.md.
if(GPDM_BENCH_LAYOUT)
  add_executable(bench_layout bench_layout.c bench_util.c)
  target_link_libraries(bench_layout PRIVATE gpdm)
endif()
