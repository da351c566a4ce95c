# Thesis Section 3.2 case study: build (Tables 3.2, 3.3; Figures 3.7, 3.8) and its figures.
CS := $(RESULTS)/case_study

.PHONY: case_study
CS_OUT := $(CS)/model.h5 $(CS)/campbell.png $(CS)/metrics.json
case_study: $(CS_OUT)

$(CS)/model.h5: configs/case_study.yaml | $(STAMP)
	@mkdir -p $(CS)
	set -o pipefail; $(ROTOR) build $< -o $@ --json | tail -n 1 > $(CS)/build.json

$(CS)/campbell.png: $(CS)/model.h5
	$(ROTOR) figures $< -d $(CS)

$(CS)/metrics.json: $(CS)/model.h5
	$(ROTOR) metrics $(CS)
