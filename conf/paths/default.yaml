# Where cached artifacts (datasets, surrogates, fitted baselines) live. $TORCHDH_CACHE wins.
cache_dir: ${oc.env:TORCHDH_CACHE,${hydra:runtime.cwd}/.cache/torchdh}
