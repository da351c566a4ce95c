# Thesis Chapter 6 test rig: build, reduce; later stages are added as they land.
TR := $(RESULTS)/thesis_rig

.PHONY: thesis_rig
TR_OUT := $(TR)/model.h5 $(TR)/campbell.png $(TR)/reduced.h5 $(TR)/metrics.json
thesis_rig: $(TR_OUT)

$(TR)/model.h5: configs/thesis_rig.yaml | $(STAMP)
	@mkdir -p $(TR)
	set -o pipefail; $(ROTOR) build $< -o $@ --json | tail -n 1 > $(TR)/build.json

$(TR)/campbell.png: $(TR)/model.h5
	$(ROTOR) figures $< -d $(TR)

$(TR)/reduced.h5: $(TR)/model.h5
	set -o pipefail; $(ROTOR) reduce $< -o $@ --json | tail -n 1 > $(TR)/reduce.json

$(TR)/metrics.json: $(TR)/model.h5 $(TR)/reduced.h5
	$(ROTOR) metrics $(TR)
