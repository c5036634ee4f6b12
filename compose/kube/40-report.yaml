---
apiVersion: "batch/v1"
kind: "Job"
metadata:
  name: "zswarm-kube100-report"
  labels:
    "app.kubernetes.io/name": "zswarm"
    "app.kubernetes.io/instance": "kube100"
    "app.kubernetes.io/version": "0.1.0"
    "app.kubernetes.io/part-of": "zswarm"
    "app.kubernetes.io/managed-by": "zswarm-kube"
    "zswarm/run": "kube100"
    "app.kubernetes.io/component": "report"
spec:
  ttlSecondsAfterFinished: 86400
  activeDeadlineSeconds: 4620
  backoffLimit: 1
  podFailurePolicy:
    rules:
      - action: "FailJob"
        onExitCodes:
          containerName: "report"
          operator: "In"
          values:
            - 1
            - 2
            - 4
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
        "app.kubernetes.io/component": "report"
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
        - name: "report"
          image: "zswarm-report:latest"
          imagePullPolicy: "IfNotPresent"
          command:
            - "zswarm"
            - "report"
            - "/runs/kube100"
            - "--wait"
            - "3600"
          env:
            - name: "ZSWARM_RUN"
              value: "kube100"
            - name: "ZSWARM_CONNECT"
              value: "tcp/zswarm-kube100-router:7447"
          volumeMounts:
            - name: "runs"
              mountPath: "/runs"
          resources:
            requests:
              cpu: "250m"
              memory: "256Mi"
            limits:
              memory: "1Gi"
          securityContext:
            allowPrivilegeEscalation: false
            capabilities:
              drop:
                - "ALL"
            runAsNonRoot: true
            runAsUser: 10001
            runAsGroup: 10001
      volumes:
        - name: "runs"
          persistentVolumeClaim:
            claimName: "zswarm-kube100-runs"
