"""Developer tooling of the Strapdown repository, outside the user's package: reliability
campaigns (strapdown_tools.reliability), host benchmarks (bench), the quaternion-filter
evaluation (qf_eval) and the one merge into build/bench/results.json (benchresults)."""
