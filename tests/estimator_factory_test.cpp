// SPDX-License-Identifier: MIT
#include "daemon/estimator_factory.hpp"

#include <gtest/gtest.h>

#include <string>

#include "estimators/dynamic_ukf.hpp"

using namespace gripforce;

namespace {
// The daemon tests' fixture (tests/make_daemon_test_data.sh): a GP2 model trained with the default map.
const std::string kModel = std::string(GRIPFORCE_BINARY_DIR) + "/test-data/daemon/gp2.gpm";
}  // namespace

TEST(EstimatorFactory, buildsTheConfiguredKindOnAMatchingModel) {
  daemon::DaemonConfig config;
  for (const est::EstimatorKind kind : {est::EstimatorKind::kGp2, est::EstimatorKind::kGp2Ukf}) {
    config.estimator.kind = kind;
    std::string error;
    const auto e = daemon::buildEstimator(config, kModel, error);
    ASSERT_TRUE(e) << error;
    EXPECT_EQ(e->kind(), kind);
  }
}

TEST(EstimatorFactory, refusesAModelOfTheOtherGpKind) {
  daemon::DaemonConfig config;
  config.estimator.kind = est::EstimatorKind::kGp3Ukf;
  std::string error;
  EXPECT_FALSE(daemon::buildEstimator(config, kModel, error));
  EXPECT_NE(error.find("the model is gp2 but [estimator] kind = \"gp3ukf\" needs a gp3 model"),
            std::string::npos)
      << error;
}

TEST(EstimatorFactory, refusesAModelTrainedWithAnotherInstrumentMap) {
  // A remapped wrist changes the coupling input as surely as a remapped jaw changes every input.
  for (int which = 0; which < 2; ++which) {
    daemon::DaemonConfig config;
    if (which == 0) {
      config.protocol.instrument.jaw_motor = {3, 2};
    } else {
      config.protocol.instrument.wrist_motor = 0;
    }
    std::string error;
    EXPECT_FALSE(daemon::buildEstimator(config, kModel, error)) << which;
    EXPECT_NE(error.find("trained with jaw motors 2, 3 and wrist motor 1"), std::string::npos) << error;
  }
}

TEST(EstimatorFactory, dynamicUkfRunsOnTheProtocolsInstrumentMap) {
  daemon::DaemonConfig config;
  config.estimator.kind = est::EstimatorKind::kDynamicUkf;
  config.protocol.instrument.jaw_motor = {0, 3};
  config.protocol.instrument.wrist_motor = 2;
  std::string error;
  const auto e = daemon::buildEstimator(config, "", error);
  ASSERT_TRUE(e) << error;
  const auto* ukf = dynamic_cast<const est::DynamicUkf*>(e.get());
  ASSERT_NE(ukf, nullptr);
  EXPECT_EQ(ukf->instrument(), config.protocol.instrument);
}
