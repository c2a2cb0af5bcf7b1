// All figure builders in one import.
export { perImageBars, imageArrows, autoArrowScale, nthSmallest } from "./images.js";
export { vectorField, regionalMap, regionGrid, REGION_STATS, imageSize, fieldArrowScale } from "./imager.js";
export { histogram, scatterEllipse, qqPlot, testRows } from "./groups.js";
export { sigmaVsRange, sigmaVsRangeCompare, rangeSamples, lacksCurves, RERUN_FOR_CURVES } from "./range.js";
export { ellipsePoints, legendProxy } from "./common.js";
export { slamPaths, slamErrorOverTime, slamNeesOverTime, settingWords } from "./slam.js";
export { occupancyMap } from "./coverage.js";
export { DEFAULT_VIEW, extrinsicsView, normaliseView, poseQuads, project, toWorld, viewMatrix } from "./poses.js";
export { perImageThresholdShape } from "./images.js";
export { trustParts, coverageBars, intrinsicsSpreadRows, systematicBars, projectionUncertaintyMap, uncertaintyVaries, uncertaintyMaps,
  imageArrowLayer, hasSmoothField, verdictOf, formChoice, FIELD_LAYERS, COVERAGE_TARGET, COVERAGE_BAND } from "./trust.js";
