# demix: the two set-up commands are `make run` and `make test`.
CARGO ?= cargo
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)
STAMP := $(shell date +%Y%m%d-%H%M%S)
# The MPI the `mpi` feature builds against: MPICH's compiler wrapper, whatever `mpicc` the
# system's alternatives name (another MPI may be installed beside it). Set MPICC to build
# against a cluster's own MPI.
export MPICC ?= $(shell command -v mpicc.mpich 2>/dev/null || echo mpicc)

.PHONY: deps build build-profiling run check test slow-tests lint bench fss-report fluctuations-report scaling-report targets-report targets-large-report cluster-report versus-report critical-report agreement-report slowing-report tolerance-report mutants clean python python-env python-test python-docs

# sundials-sys builds SUNDIALS with CMake and generates its bindings with libclang;
# plotters draws text with fontconfig and a TrueType font; tests/it/snapshot_formats.rs loads
# npy snapshots with NumPy (the system python3's, where apt installs it, or the first
# python3 on PATH); the `mpi` feature builds against MPICH (libmpich-dev) and the tests
# launch ranks with its mpiexec.
deps:
	@if ! command -v cmake >/dev/null 2>&1 || ! { ldconfig -p 2>/dev/null | grep -q libclang || ls /usr/lib/llvm-*/lib/libclang*.so* >/dev/null 2>&1; } \
		|| ! pkg-config --exists fontconfig 2>/dev/null || ! ls /usr/share/fonts/truetype/dejavu/DejaVuSans.ttf >/dev/null 2>&1 \
		|| ! { python3 -c 'import numpy' || /usr/bin/python3 -c 'import numpy'; } >/dev/null 2>&1 \
		|| ! command -v mpicc.mpich >/dev/null 2>&1 || ! command -v mpiexec.mpich >/dev/null 2>&1; then \
		echo "installing cmake, libclang, fontconfig, a font, NumPy and MPICH (needed to build SUNDIALS, draw plots, test npy snapshots and run on MPI)"; \
		$(SUDO) apt-get update -qq && $(SUDO) apt-get install -y -qq cmake libclang-dev clang pkg-config libfontconfig1-dev fonts-dejavu-core python3-numpy libmpich-dev mpich >/dev/null; \
	fi

build: deps
	$(CARGO) build --release

# The default scene, into a new directory each time (outputs are never overwritten).
run: build
	./target/release/demix run quickstart --out runs/quickstart-$(STAMP)

# fmt, and clippy on every target with the default features: the checks `make test` (and so
# CI) makes while it builds the tests, for a developer who wants them alone. Clippy runs in
# the release profile, as the tests build, so the two share the build scripts' work
# (SUNDIALS' CMake build among them).
check: deps
	$(CARGO) fmt --check
	$(CARGO) clippy --release --all-targets -- -D warnings

# `check`, and clippy on the library without MPI (the `mpi` feature off). Its dependencies'
# features differ from the tests', so cargo checks about 140 crates again: developers run
# it before a change that touches MPI code, CI does not.
lint: check
	$(CARGO) clippy --release --lib --no-default-features -- -D warnings
	$(CARGO) clippy --release -p demix-python --all-targets -- -D warnings

# `make test` lints as it builds: clippy-driver wraps rustc for this workspace's own crates
# (RUSTC_WORKSPACE_WRAPPER) while they compile for the tests, with `-D warnings` in
# CLIPPY_ARGS as `cargo clippy` hands it over. The lints are `check`'s, every target (benches
# too, built and not run), without checking the crate and its ~140 dependencies a second
# time: two minutes of a fresh clone's make test. Both cargo commands carry the wrapper, so
# the second compiles nothing again.
LINTED := RUSTC_WORKSPACE_WRAPPER=clippy-driver CLIPPY_ARGS=-D__CLIPPY_HACKERY__warnings__CLIPPY_HACKERY__
test: deps
	$(CARGO) fmt --check
	$(LINTED) $(CARGO) test --release --all-targets --no-run
	$(LINTED) $(CARGO) test --release
	$(MAKE) python-test

# The tests too long for `make test`'s budget (each names its cost), `#[ignore]`d there:
# the trapezoidal scheme's block cumulant with surface tension against a long sampler chain
# (issue 38, about a minute of CPU).
slow-tests: deps
	$(CARGO) test --release --test it -- --ignored fluctuating::the_trapezoidal_block_cumulant

# The benches and the reports in the `profiling` profile: the release build with line
# tables and symbols, for perf and the flame graphs of a report's runs.
build-profiling: deps
	$(CARGO) build --profile profiling

bench: deps
	$(CARGO) bench --profile profiling

# docs/fluctuations/ (fluctuations.md, its CSVs and pictures): the fluctuating equations
# against quadrature, the Gaussian theory, the sampler and the linear theory; the step's
# error and order, the energy error, the boundary, the cost (about ten minutes; the runs
# stay in docs/fluctuations/work, not committed).
fluctuations-report: build-profiling
	./target/profiling/demix-maint fluctuations-report --out docs/fluctuations

# docs/scaling/ (scaling.md, .csv, .png) from the estimates `make bench` (or
# `cargo bench --bench kernels`) left in target/criterion, with memory per particle
# measured by child runs. After DEMIX_BENCH_QUICK=1, use
# `target/profiling/demix-maint scaling-report --quick --out target/scaling-quick` instead.
scaling-report: build-profiling
	./target/profiling/demix-maint scaling-report --criterion-dir target/criterion --out docs/scaling

# docs/targets/ (targets.md, targets.csv): the headline runs, each a child demix run
# measured from outside (about 15 minutes). `demix-maint targets-report --quick --out DIR` is a
# smoke run on small lattices.
targets-report: build-profiling
	./target/profiling/demix-maint targets-report --out docs/targets

# docs/targets-large/: the throughput targets (issue 14), a 1024x1024 coarsening run to
# t = 1e7 and a 128^3 run to t = 1e6, measured from outside (about two hours).
targets-large-report: build-profiling
	./target/profiling/demix-maint targets-report --large --out docs/targets-large

# docs/versus-d02597e/ (versus.md, versus.csv): this build against the d02597e binary on the
# 1024x1024 coarsening run to t = 1e5, alternately in two pairs (issue 27's ratios; about
# eight minutes). REF is the reference demix, built from that commit:
#   git worktree add /tmp/ref-d02597e d02597e && (cd /tmp/ref-d02597e && cargo build --release)
#   make versus-report REF=/tmp/ref-d02597e/target/release/demix
versus-report: build-profiling
	@test -n "$(REF)" || { echo "versus-report: set REF to the reference demix binary"; exit 2; }
	./target/profiling/demix-maint versus-report --reference $(REF) --out docs/versus-d02597e

# docs/tolerance-256/ (tolerance.md, tolerance.csv): the 256x256 coarsening run to t = 1e7
# at four tolerances, each held against the tightest: steps, time, L1(t) and its exponent
# (about seven minutes; the runs themselves stay in docs/tolerance-256/rtol-*, not committed).
tolerance-report: build-profiling
	./target/profiling/demix tolerance coarsening_ensemble --rtols 1e-4,1e-5,1e-6,1e-7 \
		--set run.snapshots=0 --out docs/tolerance-256 --quiet

# docs/fss-2d/ (fss.md, fss.json, fss.csv and pictures): finite-size scaling of the
# quickstart fluid (surface tension 1) at k_B = 1 in the semigrand ensemble, sizes 16 to 256
# at five bath temperatures near T_c, each a `demix sample --ensemble semigrand` child of
# 6000 sweeps (about 25 minutes in all on 2 cores); docs/fss-2d/crossover/kb-0.1 and kb-0.01
# the same at k_B = 0.1 and 0.01, sizes 16 to 64 (about 2 and 10 minutes), and
# docs/fss-2d/crossover/ their pairs against L / xi_G; docs/fss-3d/ coarsening_64cube's
# fluid (q = 0.5) at k_B = 1, sizes 8 to 32 (about 40 minutes). Each report states its
# children's cost; the runs stay in docs/fss-*/**/L*-T-*, not committed.
FSS_2D := quickstart --set fluctuations.k_B=1 --set run.snapshots=0
FSS_SMALL_KB := quickstart --set run.snapshots=0 --sizes 16,32,64 --jobs 1 --force --quiet
fss-report: build-profiling
	./target/profiling/demix fss $(FSS_2D) --sizes 16,32,64,128,256 \
		--temperatures 0.666,0.668,0.67,0.672,0.674 --sweeps 6000 --jobs 1 --out docs/fss-2d --force --quiet
	./target/profiling/demix fss $(FSS_SMALL_KB) --set fluctuations.k_B=0.1 \
		--temperatures 0.944,0.948,0.952,0.956,0.96 --sweeps 6000 --out docs/fss-2d/crossover/kb-0.1
	./target/profiling/demix fss $(FSS_SMALL_KB) --set fluctuations.k_B=0.01 \
		--temperatures 0.993,0.994,0.995,0.996,0.997 --sweeps 12000 --out docs/fss-2d/crossover/kb-0.01
	./target/profiling/demix-maint crossover-report --out docs/fss-2d/crossover \
		docs/fss-2d docs/fss-2d/crossover/kb-0.1 docs/fss-2d/crossover/kb-0.01
	./target/profiling/demix fss coarsening_64cube --set fluctuations.k_B=1 --set run.snapshots=0 \
		--sizes 8,16,32 --temperatures 0.912,0.914,0.916,0.918,0.92 --sweeps 4000 --jobs 1 \
		--out docs/fss-3d --force --quiet

# docs/critical-2d/ (kb-1/ and kb-0.1/: critical.md, critical.csv and pictures): the block
# analysis of the fluctuating model on 32x32 with surface tension at k_B = 1 and 0.1, each
# temperature a `demix sample` child of 20000 sweeps (about a minute); kb-1-64/ and
# kb-1-128/ the same at k_B = 1 on 64x64 and 128x128, more temperatures near T_c (about 9
# and 30 minutes); docs/critical-3d/kb-1/ 16^3 (coarsening_64cube's fluid and q = 0.5, about
# 15 minutes). Each report states its children's cost; the runs stay in docs/critical-*/*/T-*,
# not committed.
CRITICAL_SCENE := quickstart --set solver.method=euler_maruyama --set run.snapshots=0
CRITICAL_32 := $(CRITICAL_SCENE) --set lattice.particles_per_side=32 --set lattice.box=180
critical-report: build-profiling
	./target/profiling/demix critical $(CRITICAL_32) --set fluctuations.k_B=1 \
		--temperatures 0.4,0.5,0.6,0.7,0.8,0.9,1.0 --sweeps 20000 --jobs 2 --out docs/critical-2d/kb-1 --force --quiet
	./target/profiling/demix critical $(CRITICAL_32) --set fluctuations.k_B=0.1 \
		--temperatures 0.7,0.75,0.8,0.85,0.9,0.95,1.0 --sweeps 20000 --jobs 2 --out docs/critical-2d/kb-0.1 --force --quiet
	./target/profiling/demix critical $(CRITICAL_SCENE) --set lattice.particles_per_side=64 --set lattice.box=360 \
		--set fluctuations.k_B=1 --temperatures 0.45,0.48,0.51,0.54,0.57,0.6,0.63,0.66,0.7,0.8 \
		--sweeps 40000 --jobs 1 --out docs/critical-2d/kb-1-64 --force --quiet
	./target/profiling/demix critical $(CRITICAL_SCENE) --set lattice.particles_per_side=128 --set lattice.box=720 \
		--set fluctuations.k_B=1 --temperatures 0.5,0.54,0.57,0.59,0.61,0.63,0.66,0.7 \
		--sweeps 40000 --jobs 1 --fit 0.01,0.06 --out docs/critical-2d/kb-1-128 --force --quiet
	./target/profiling/demix critical coarsening_64cube --set lattice.particles_per_side=16 --set lattice.box=90 \
		--set solver.method=euler_maruyama --set run.snapshots=0 --set fluctuations.k_B=1 \
		--temperatures 0.7,0.74,0.78,0.8,0.82,0.84,0.86,0.88,0.9,0.95 --sweeps 30000 --jobs 1 --fit 0.03,0.1 \
		--out docs/critical-3d/kb-1 --force --quiet

# docs/critical-2d/agreement/ (agreement.md, sample/, dynamics/): the fluctuating dynamics'
# block analysis against the sampler's on 16x16 with surface tension above T_c (a few
# minutes; the runs stay in docs/critical-2d/agreement/*/T-*).
agreement-report: build-profiling
	./target/profiling/demix-maint agreement-report --out docs/critical-2d/agreement

# docs/slowing-2d/kb-1/ (slowing.md, slowing.csv, slowing.png): critical slowing down with
# fluctuations at k_B = 1, the quickstart's fluid and spacing with D = 0.3, boxes of 8 to 16
# particles a side from T = 0.68, each a fluctuating run whose times scale as n^4 (about 12
# minutes, most of it the 16x16 run; 20x20 would take about an hour alone; the runs stay in
# docs/slowing-2d/*/n-*).
slowing-report: build-profiling
	./target/profiling/demix relaxation quickstart --set lattice.particles_per_side=8 --set lattice.box=45 \
		--set transport.diffusion=0.3 --set solver.method=euler_maruyama --set run.snapshots=0 \
		--set fluctuations.k_B=1 --set run.t_end=40000 --set run.average_from=2000 --set run.outputs=4000 \
		--set run.spacing=linear --sizes 8,10,12,16 --temperatures 0.68 --out docs/slowing-2d/kb-1 --force --quiet

# docs/cluster/ (cluster.md, cluster.json): strong scaling from 1 to 2 MPI ranks, the
# exchange volumes per step, and the projected time per step on a cluster (a few minutes).
cluster-report: build-profiling
	./target/profiling/demix-maint cluster-report --out docs/cluster

# Mutation testing of the physics (RHS, pair fluxes, thermodynamics, kernel, Jacobian)
# against the tests that measure it; results in mutants.out/. Hours for every mutant on
# 2 cores: MUTANTS_ARGS="--shard 0/4" runs a quarter (round-robin with --sharding).
MUTANT_FILES := src/physics/pair.rs src/physics/thermo.rs src/physics/kernel.rs src/physics/model.rs src/newton/jacobian.rs src/physics/structure.rs
# The suites that measure them: the library's own tests of physics/ and newton/, and the
# integration suites of the same names (one test binary, `tests/it`, selected by module).
MUTANT_TESTS := --lib --test it -- physics:: newton:: linear_theory:: properties:: jacobian:: conservation:: terms:: structure::
mutants: deps
	command -v cargo-mutants >/dev/null || $(CARGO) install cargo-mutants --locked
	$(CARGO) mutants --profile mutants $(addprefix -f ,$(MUTANT_FILES)) $(MUTANTS_ARGS) -- $(MUTANT_TESTS)

# The Python package (python/, issue 40): a venv in python/.venv with maturin, NumPy, pandas,
# pytest and matplotlib from PyPI, the native module built into it (the workspace's target
# directory: only the demix crate without MPI and pyo3 compile again), and the `demix`
# command line linked into its bin/ (the studies run it, as their children are). PYTHON
# picks the interpreter (3.10 or later).
PYTHON ?= python3
VENV := python/.venv
python: deps
	$(CARGO) build --release --bin demix
	$(MAKE) python-env

# The venv and the native module, linking whatever target/release/demix there is (`make
# test` has just built it: a `cargo build` after `cargo test` would compile the crate again,
# the dev-dependencies' features being unified into the test build only).
python-env:
	test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install -q --disable-pip-version-check maturin numpy pandas pytest matplotlib
	cd python && VIRTUAL_ENV=$(CURDIR)/$(VENV) PATH=$(CURDIR)/$(VENV)/bin:$$PATH maturin develop --release -q
	ln -sf $(CURDIR)/target/release/demix $(VENV)/bin/demix
	@echo "demix for Python is in $(VENV): . $(VENV)/bin/activate && python -c 'import demix'"
	@echo "for Jupyter: $(VENV)/bin/pip install ipykernel && $(VENV)/bin/python -m ipykernel install --user --name demix"

# The Python package's tests (part of `make test`, after the Rust tests built the CLI).
python-test: python-env
	cd python && .venv/bin/python -m pytest -q

# docs/python.md and its figure, from the worked example python/examples/notebook.py.
python-docs: python
	$(VENV)/bin/python python/examples/notebook.py --out docs

clean:
	$(CARGO) clean
