# granbench: make setup | demo | paper | compare | test | verify | bench | bench-all | lint
PYTHON ?= python3
PIP ?= $(PYTHON) -m pip
ENGINE_PACKAGES = liggghts yade lammps

.PHONY: setup engines install test unit verify lint bench bench-all demo paper paper-report fig3a-report fig3a-travel-report fig3a-long-report sinkage-report drag-engines-report point-load-engines-report point-load-engines-paired-report drag-report point-load-report agreement-report compare-report compare-paired-report compare clean

setup: engines install

# The engines come from Debian; installed only when missing and only as root. Chromium
# (headless) is what the tests open the HTML reports in.
engines:
	@missing=""; \
	command -v liggghts >/dev/null || missing="$$missing liggghts"; \
	test -x /usr/bin/yade-double || missing="$$missing yade"; \
	command -v lmp >/dev/null || missing="$$missing lammps"; \
	command -v chromium >/dev/null || missing="$$missing chromium"; \
	if [ -n "$$missing" ]; then \
	  if [ "$$(id -u)" = 0 ]; then \
	    apt-get update -q && DEBIAN_FRONTEND=noninteractive \
	      apt-get install -y -q --no-install-recommends $$missing; \
	  else echo "missing engines:$$missing; as root: apt-get install --no-install-recommends$$missing"; exit 1; fi; \
	fi

install:
	$(PIP) install -q ".[test]"

# The README's main job: a quick stability diagram (studies/quick.toml) and its report.
demo:
	$(PYTHON) -m granbench run studies/quick.toml
	$(PYTHON) -m granbench report results/quick

# The README's test command: lint, unit and engine tests, then the verification suite.
test: lint unit verify

# The paper's figure 3(a) (hours on 2 cores) and one small grid on all three engines.
paper:
	$(PYTHON) -m granbench run studies/paper-fig3a.toml
	$(PYTHON) -m granbench pack data/paper-fig3a
	$(MAKE) fig3a-report

# The committed studies' figures, tables and findings, rebuilt from data/ without an engine.
paper-report: fig3a-report fig3a-travel-report fig3a-long-report drag-report point-load-report \
  drag-engines-report point-load-engines-report point-load-engines-paired-report \
  compare-report compare-paired-report \
  sinkage-report agreement-report

# the engines' agreement table from the comparison studies committed so far
AGREEMENT_DIRS = $(dir $(wildcard data/compare/study.json data/compare-paired/study.json \
  data/point-load-engines/study.json data/point-load-engines-paired/study.json \
  data/drag-engines/study.json))
agreement-report:
	$(PYTHON) -m granbench agreement $(AGREEMENT_DIRS) --wide --csv docs/agreement.csv \
	  > docs/agreement.md

fig3a-report:
	$(PYTHON) -m granbench report data/paper-fig3a
	mkdir -p docs/paper-fig3a
	cp data/paper-fig3a/report/diagram.png data/paper-fig3a/report/phi.csv docs/paper-fig3a/
	$(PYTHON) -m granbench findings data/paper-fig3a --drag data/drag \
	  --json docs/paper-fig3a/findings.json > docs/paper-fig3a/findings.txt

# the same packings and rows at l* = 20 d: how far plates travel before they stop
fig3a-travel-report:
	$(PYTHON) -m granbench report data/fig3a-travel
	mkdir -p docs/fig3a-travel
	cp data/fig3a-travel/report/phi.csv docs/fig3a-travel/
	$(PYTHON) -m granbench findings data/fig3a-travel \
	  --json docs/fig3a-travel/findings.json > docs/fig3a-travel/findings.txt

# the Delta-theta 6-10 rows on a 60 d bed at l* = 40 d
fig3a-long-report:
	$(PYTHON) -m granbench report data/fig3a-long
	mkdir -p docs/fig3a-long
	cp data/fig3a-long/report/diagram.png data/fig3a-long/report/phi.csv docs/fig3a-long/
	$(PYTHON) -m granbench findings data/fig3a-long --drag data/drag \
	  --json docs/fig3a-long/findings.json > docs/fig3a-long/findings.txt

# heavy-plate tracks at two grain stiffnesses
sinkage-report:
	$(PYTHON) -m granbench report data/sinkage-stiffness
	mkdir -p docs/sinkage-stiffness
	cp data/sinkage-stiffness/report/phi.csv docs/sinkage-stiffness/
	$(PYTHON) -m granbench findings data/sinkage-stiffness \
	  --json docs/sinkage-stiffness/findings.json > docs/sinkage-stiffness/findings.txt

# the slider grid on the three engines
compare-report:
	$(PYTHON) -m granbench compare data/compare
	mkdir -p docs/compare
	cp data/compare/compare/points.csv data/compare/compare/grid_test.csv \
	  data/compare/compare/theta_a.csv data/compare/compare/theta_a_pairs.csv \
	  data/compare/compare/timing.csv data/compare/compare/compare.png docs/compare/

# the same slider grid on paired beds (LIGGGHTS pours every packing for the three engines)
compare-paired-report:
	$(PYTHON) -m granbench compare data/compare-paired
	mkdir -p docs/compare-paired
	cp data/compare-paired/compare/points.csv data/compare-paired/compare/grid_test.csv \
	  data/compare-paired/compare/theta_a.csv data/compare-paired/compare/theta_a_pairs.csv \
	  data/compare-paired/compare/timing.csv data/compare-paired/compare/compare.png \
	  docs/compare-paired/

# mu(P*) on the three engines
drag-engines-report:
	$(PYTHON) -m granbench compare data/drag-engines
	mkdir -p docs/drag-engines
	cp data/drag-engines/compare/points.csv data/drag-engines/compare/agreement.csv \
	  data/drag-engines/compare/mean_test.csv docs/drag-engines/

# the point-load threshold and the layers' theta_a on the four engines
point-load-engines-report:
	$(PYTHON) -m granbench compare data/point-load-engines
	mkdir -p docs/point-load-engines
	cp data/point-load-engines/compare/points.csv data/point-load-engines/compare/mean_test.csv \
	  data/point-load-engines/compare/theta_a.csv \
	  data/point-load-engines/compare/theta_a_pairs.csv docs/point-load-engines/
	$(PYTHON) -m granbench findings data/point-load-engines \
	  --json docs/point-load-engines/findings.json > docs/point-load-engines/findings.txt

# the same on paired layers (LIGGGHTS pours each layer for the four engines)
point-load-engines-paired-report:
	$(PYTHON) -m granbench compare data/point-load-engines-paired
	mkdir -p docs/point-load-engines-paired
	cp data/point-load-engines-paired/compare/points.csv \
	  data/point-load-engines-paired/compare/mean_test.csv \
	  data/point-load-engines-paired/compare/theta_a.csv \
	  data/point-load-engines-paired/compare/theta_a_pairs.csv docs/point-load-engines-paired/
	$(PYTHON) -m granbench findings data/point-load-engines-paired \
	  --json docs/point-load-engines-paired/findings.json \
	  > docs/point-load-engines-paired/findings.txt

drag-report:
	$(PYTHON) -m granbench report data/drag --longer data/drag-long
	mkdir -p docs/drag
	cp data/drag/report/mu.png data/drag/report/mu.csv docs/drag/
	$(PYTHON) -m granbench findings data/drag --slower data/drag-slow --longer data/drag-long \
	  --json docs/drag/findings.json > docs/drag/findings.txt

point-load-report:
	$(PYTHON) -m granbench report data/point-load
	mkdir -p docs/point-load
	cp data/point-load/report/threshold.png data/point-load/report/threshold.csv docs/point-load/
	$(PYTHON) -m granbench findings data/point-load \
	  --json docs/point-load/findings.json > docs/point-load/findings.txt

compare:
	$(PYTHON) -m granbench run studies/compare.toml
	$(PYTHON) -m granbench compare data/compare

# One test file per worker and one worker per core: the engine tests are single-threaded.
unit:
	$(PYTHON) -m pytest -q -n auto --dist loadfile

verify:
	$(PYTHON) -m granbench verify --json results/verify.json

# Benchmarks (write bench/results/, then results/bench-report/index.html, not kept). `bench` is the
# short set (about 20 min: reference DEM vs LIGGGHTS speed and instructions under valgrind,
# wrapper overhead, contact-level accuracy); `bench-all` adds what takes hours (stability,
# scene accuracy, scene wall times and skips, the naive slider point).
bench:
	$(PYTHON) -m granbench.bench.reference_bench
	$(PYTHON) -m granbench.bench.instructions
	$(PYTHON) -m granbench bench overhead
	$(PYTHON) -m granbench bench accuracy
	$(PYTHON) -m granbench bench report

bench-all: bench
	$(PYTHON) -m granbench bench stability
	$(PYTHON) -m granbench bench accuracy --scene all
	$(PYTHON) -m granbench.bench.scene_bench
	$(PYTHON) -m granbench.bench.naive_slider
	$(PYTHON) -m granbench.bench.skips_bench
	$(PYTHON) -m granbench bench report

lint:
	$(PYTHON) -m ruff check granbench tests

clean:
	rm -rf build dist *.egg-info .pytest_cache results/verify.json
