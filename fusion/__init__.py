"""The navigation filter (Park & Gao 2008 and beyond); see docs/filter.md.

navigator   Navigator: the real-time closed-loop error-state filter (predict/update/pose)
config      FilterConfig: the [filter] table
modelsets   named model sets (paper-rc, paper-gm, paper-ar, full) -> blocks and aids
blocks      sensor-error state blocks: random constant, Gauss-Markov, AR(p), white
kalman      pure Kalman functions (propagate, innovation, NIS, update, RTS gain)
standstill  standstill detector from IMU (+ GPS) for ZUPT/ZARU
smoother    offline RTS smoother over a recorded drive
stage       FilterStage: the one driver of the Navigator (time rules, pose cadence,
            GPS withholding for Table 4, the error guard); run/merge for batch use
timing      IMU time offset and GPS velocity latency from the drive itself
geodesy     local north/east tangent plane; mounting: sensor -> body rotation
models      shipped sensor models (load_default); sensor_model: the model file; pose: output
"""
