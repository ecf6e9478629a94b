# Two commands for a newcomer: `make run` and `make test`. Both set everything up on first use.
#
# TORCH_SPEC picks the torch build. The default resolves to a CPU build on the project's CPU
# machines; on a GPU machine pass a CUDA build, e.g. `make test TORCH_SPEC="torch==2.13.0"`
# with a CUDA index configured for pip (PIP_INDEX_URL / PIP_EXTRA_INDEX_URL).
PYTHON ?= python3.11
TORCH_SPEC ?= torch==2.13.0
VENV := .venv
BIN := $(VENV)/bin
INSTALLED := $(VENV)/.installed
RENDER_CHECKED := $(VENV)/.render-checked
ARGS ?=

.PHONY: run test setup render-setup clean-venv

run: setup
	$(BIN)/auxdistill-train $(ARGS)

# The whole suite; ARGS="-m 'not slow'" leaves out the tests that launch processes, CPU worker pools
# or real ManiSkill envs (a quick loop). TEST_WORKERS pytest-xdist processes share the files of
# the suite (a file's tests stay in one process, with its module fixtures); TEST_WORKERS=0 runs
# it in this process.
TEST_WORKERS ?= 2
test: setup
	$(BIN)/python -m pytest -n $(TEST_WORKERS) --dist loadfile $(ARGS)

setup: $(INSTALLED) $(RENDER_CHECKED)

$(INSTALLED): pyproject.toml constraints.txt
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --disable-pip-version-check "$(TORCH_SPEC)"
	$(BIN)/python -m pip install -q --disable-pip-version-check -c constraints.txt -e ".[dev]"
	@# gymnasium >= 1.0 reads no plugin entry points: a startup hook registers the env ids instead
	$(BIN)/python -m tasks.registration --install-startup-hook
	@touch $@

# Installs Mesa lavapipe (CPU Vulkan) when SAPIEN cannot render and apt is usable as root.
# The stamp is written only once rendering works, so a later run retries; state-only
# simulation needs no Vulkan driver at all.
$(RENDER_CHECKED): $(INSTALLED) scripts/setup_vulkan.sh
	@bash scripts/setup_vulkan.sh $(BIN)/python && touch $@ || true

render-setup:
	@rm -f $(RENDER_CHECKED)
	@$(MAKE) --no-print-directory $(RENDER_CHECKED)

clean-venv:
	rm -rf $(VENV)
