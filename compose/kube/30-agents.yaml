---
apiVersion: "batch/v1"
kind: "Job"
metadata:
  name: "zswarm-kube100-agent"
  labels:
    "app.kubernetes.io/name": "zswarm"
    "app.kubernetes.io/instance": "kube100"
    "app.kubernetes.io/version": "0.1.0"
    "app.kubernetes.io/part-of": "zswarm"
    "app.kubernetes.io/managed-by": "zswarm-kube"
    "zswarm/run": "kube100"
    "app.kubernetes.io/component": "agent"
spec:
  ttlSecondsAfterFinished: 86400
  activeDeadlineSeconds: 4620
  completionMode: "Indexed"
  completions: 100
  parallelism: 100
  backoffLimitPerIndex: 5
  podFailurePolicy:
    rules:
      - action: "FailJob"
        onExitCodes:
          containerName: "agent"
          operator: "In"
          values:
            - 2
      - action: "FailIndex"
        onExitCodes:
          containerName: "agent"
          operator: "In"
          values:
            - 4
      - action: "Ignore"
        onExitCodes:
          containerName: "agent"
          operator: "In"
          values:
            - 3
      - action: "Ignore"
        onPodConditions:
          - type: "DisruptionTarget"
  template:
    metadata:
      labels:
        "app.kubernetes.io/name": "zswarm"
        "app.kubernetes.io/instance": "kube100"
        "app.kubernetes.io/version": "0.1.0"
        "app.kubernetes.io/part-of": "zswarm"
        "app.kubernetes.io/managed-by": "zswarm-kube"
        "zswarm/run": "kube100"
        "app.kubernetes.io/component": "agent"
    spec:
      restartPolicy: "Never"
      serviceAccountName: "zswarm-kube100"
      automountServiceAccountToken: false
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: "RuntimeDefault"
      containers:
        - name: "agent"
          image: "zswarm-agent:latest"
          imagePullPolicy: "IfNotPresent"
          env:
            - name: "ZSWARM_RUN"
              value: "kube100"
            - name: "ZSWARM_CONNECT"
              value: "tcp/zswarm-kube100-router:7447"
            - name: "ZSWARM_HEARTBEAT"
              value: "/tmp/zswarm.heartbeat"
          startupProbe:
            exec:
              command:
                - "sh"
                - "-c"
                - "test \"$(( $(date +%s) - $(stat -c %Y /tmp/zswarm.heartbeat 2>/dev/null || echo 0) ))\" -lt 15"
            initialDelaySeconds: 0
            periodSeconds: 10
            timeoutSeconds: 2
            failureThreshold: 19
          livenessProbe:
            exec:
              command:
                - "sh"
                - "-c"
                - "test \"$(( $(date +%s) - $(stat -c %Y /tmp/zswarm.heartbeat 2>/dev/null || echo 0) ))\" -lt 15"
            initialDelaySeconds: 0
            periodSeconds: 10
            timeoutSeconds: 2
            failureThreshold: 3
          resources:
            requests:
              cpu: "25m"
              memory: "64Mi"
            limits:
              memory: "160Mi"
          securityContext:
            allowPrivilegeEscalation: false
            capabilities:
              drop:
                - "ALL"
            runAsNonRoot: true
            runAsUser: 10001
            runAsGroup: 10001
