.PHONY: run test setup
run:
	scripts/run.sh
test:
	scripts/test.sh
setup:
	scripts/setup.sh
