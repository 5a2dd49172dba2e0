# Two commands do all set-up on a fresh machine:
#   make demo   the whole graph on the bundled sample bag
#   make test   the test suite
# Both create or update .venv first (scripts/setup_venv.sh skips what is done).

PY := .venv/bin/python
OUT ?= out/demo

.PHONY: setup test test-numpy1 demo lint bench colcon clean

setup:
	@bash scripts/setup_venv.sh

test: setup
	$(PY) -m pytest $(PYTEST_ARGS)

# The ROS-free core against numpy 1.26 (apt Jazzy's), in .venv-numpy1.
test-numpy1:
	@bash scripts/test_numpy1.sh

demo: setup
	.venv/bin/muppet3d demo --out $(OUT)

bench: setup
	.venv/bin/muppet3d bench --out out/bench

lint: setup
	.venv/bin/ruff check .
	.venv/bin/ruff format --check .

# The ROS-lab build, into build/colcon and install/ (see README).
colcon: setup
	. .venv/bin/activate && CMAKE_PREFIX_PATH=$$VIRTUAL_ENV AMENT_PREFIX_PATH=$$VIRTUAL_ENV colcon build \
	  --build-base build/colcon --install-base install \
	  --cmake-args -DPython3_EXECUTABLE=$$VIRTUAL_ENV/bin/python -DBUILD_TESTING=OFF

clean:
	rm -rf build install log out .pytest_cache
