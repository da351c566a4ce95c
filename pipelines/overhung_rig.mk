# A second rig, not the thesis's (configs/overhung_rig.yaml): a single-overhung rotor with
# one magnetic bearing to one cantilevered shaft; its virtual rig
# (configs/overhung_rig_truth.yaml) differs from the nominal model in structure (base plate,
# cross-coupled impeller stiffness, amplifier lag). Build, reduce, one PRBS record, identify,
# synth PD and H-infinity, run-downs without control and with each controller, metrics.
# Every default derives from this rig; tests/test_no_thesis_numbers.py greps its report
# section and printed summaries for thesis numbers.
OV := $(RESULTS)/overhung_rig
OV_TRUTH := configs/overhung_rig_truth.yaml
OV_REC := $(OV)/records
OV_RUNDOWN := --truth $(OV_TRUTH) --profile ramp:20 --end-speed 80

.PHONY: overhung_rig
OV_FIGS := $(OV)/campbell.png $(OV)/pd.response.png $(OV)/hinf.response.png \
           $(OV)/rundown_none_cascade.png $(OV)/rundown_pd_cascade.png \
           $(OV)/rundown_hinf_cascade.png
OV_OUT := $(OV)/model.h5 $(OV)/reduced.h5 $(OV_REC)/prbs_id.h5 $(OV)/identified.h5 \
          $(OV)/pd.h5 $(OV)/hinf.h5 $(OV)/rundown_none.h5 $(OV)/rundown_pd.h5 \
          $(OV)/rundown_hinf.h5 $(OV)/metrics.json $(OV_FIGS)
overhung_rig: $(OV_OUT)

$(OV)/model.h5: configs/overhung_rig.yaml | $(STAMP)
	@mkdir -p $(OV)
	set -o pipefail; $(ROTOR) build $< -o $@ --json | tail -n 1 > $(OV)/build.json

$(OV)/reduced.h5: $(OV)/model.h5
	set -o pipefail; $(ROTOR) reduce $< -o $@ --json | tail -n 1 > $(OV)/reduce.json

# a small PRBS keeps the nonlinear bearing in its linear range
$(OV_REC)/prbs_id.h5: $(OV_TRUTH) | $(STAMP)
	@mkdir -p $(OV_REC)
	$(ROTOR) measure $< --test prbs --seed 31 --duration 2 --amplitude 0.02 \
	  --sample-rate 4000 --control-rate 8000 -o $@

$(OV)/identified.h5: $(OV)/model.h5 $(OV_REC)/prbs_id.h5 configs/overhung_rig_params.yaml
	set -o pipefail; $(ROTOR) identify $< $(OV_REC)/prbs_id.h5 \
	  --params configs/overhung_rig_params.yaml -o $@ --json | tail -n 1 > $(OV)/identify.json

$(OV)/pd.h5: $(OV)/identified.h5
	set -o pipefail; $(ROTOR) synth pd $< -o $@ --json | tail -n 1 > $(OV)/pd.json
$(OV)/hinf.h5: $(OV)/identified.h5
	set -o pipefail; $(ROTOR) synth hinf $< -o $@ --json | tail -n 1 > $(OV)/hinf.json

# run-downs on the virtual rig: spin-up at 20 Hz/s to the top speed or touchdown, coast-down
# to 80 Hz (below the critical)
$(OV)/rundown_none.h5: $(OV)/identified.h5 $(OV_TRUTH)
	set -o pipefail; $(ROTOR) rundown $< $(OV_RUNDOWN) -o $@ --json \
	  | tail -n 1 > $(OV)/rundown_none.json
$(OV)/rundown_%.h5: $(OV)/identified.h5 $(OV)/%.h5 $(OV)/rundown_none.h5 $(OV_TRUTH)
	set -o pipefail; $(ROTOR) rundown $< $(OV_RUNDOWN) --controller $(OV)/$*.h5 -o $@ \
	  --calibration $(OV)/rundown_none.h5 --json | tail -n 1 > $(OV)/rundown_$*.json

$(OV)/metrics.json: $(filter %.h5,$(OV_OUT))
	$(ROTOR) metrics $(OV)

# figures: model (Campbell with API 684 margins, modes, probe responses), controllers (loop
# figures), run-down analysis (cascade, 1x Bode and polar, orbits)
$(OV)/campbell.png: $(OV)/model.h5
	$(ROTOR) figures $< -d $(OV)
$(OV)/%.response.png: $(OV)/%.h5
	$(ROTOR) figures $< -d $(OV)
$(OV)/rundown_%_cascade.png: $(OV)/rundown_%.h5 $(OV)/model.h5
	$(ROTOR) figures $< -d $(OV) --model $(OV)/model.h5
