.PHONY: setup demo test lint

setup:
	bash scripts/setup.sh

demo: setup
	.venv/bin/stowbot demo

test: setup
	.venv/bin/python -m pytest -q

lint: setup
	.venv/bin/ruff check cli services tests
